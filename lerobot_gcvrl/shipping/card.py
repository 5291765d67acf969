"""The policy card (README.md, with the hub's YAML header) and ship_info.json: the env, the training run, the
held-out eval with its Wilson interval and each episode, in words and in numbers."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

from lerobot_gcvrl.machine import machine_description
from lerobot_gcvrl.shipping.source import (ENV_FIELDS, checkpoint_step, config_label, env_config, env_flags,
                                           success_rule, train_wall_min)
from lerobot_gcvrl.shipping.source import train_command as command_of
from lerobot_gcvrl.stats import wilson_interval

SHIP_INFO, EVAL_INFO, CARD, STRIP = "ship_info.json", "eval_info.json", "README.md", "success_strip.jpg"


def pct(x: float) -> str:
    return f"{100 * x:.1f}".rstrip("0").rstrip(".")


def card_front_matter(info: dict) -> str:
    """The hub's YAML header: license, library, pipeline tag, tags and the demo dataset."""
    meta = {"license": "apache-2.0", "library_name": "lerobot", "pipeline_tag": "robotics",
            "tags": ["robotics", "lerobot", "gcvrl_tdmpc", "adroit", info["env"]["task"], "goal-conditioned",
                     "reinforcement-learning"], "model_name": "gcvrl_tdmpc"}
    if info.get("dataset_repo_id"):
        meta["datasets"] = [info["dataset_repo_id"]]
    yaml = ["---"]
    for k, v in meta.items():
        if isinstance(v, list):
            yaml += [f"{k}:"] + [f"- {x}" for x in v]
        else:
            yaml.append(f"{k}: {v}")
    yaml.append("---")
    return "\n".join(yaml)


def training_summary(online: dict) -> str:
    """What the policy learned from, in words: demos or not, and its online rewards."""
    demos = "from five demonstrations" if online.get("bc_pretrain") or online.get("demo_schedule") != "none" \
        else "without demonstrations"
    rewards = [r for r, on in (("a VIP goal-image reward", online.get("use_vip_reward")),
                               ("the sparse success reward", online.get("use_sparse_reward"))) if on]
    return f"{demos} with {' + '.join(rewards) or 'no online reward'}, no hand-written dense reward"


PRECISION_WORDS = {"bf16": "bf16 autocast, native on this CPU (R's and Q's last layers fp32)",
                   "fp32": "fp32 (bf16 autocast off, or no native bf16 on this CPU)"}


def other_evals_section(info: dict) -> str:
    """The same seeds in another precision: a policy near 10 % can flip episodes on tiny numeric changes, so the
    card shows how much its number moves between what bf16 CPUs and the others compute."""
    others = info.get("other_evals") or []
    if not others:
        return ""
    e = info["eval"]
    rows = [f"| {e.get('precision', 'fp32')} (above) | {info['eval_machine']} | {e['successes']}/{e['episodes']} "
            f"({pct(e['wilson_ci95'][0])}-{pct(e['wilson_ci95'][1])} %) | – | – |"]
    rows += [f"| {o['precision']} | {o['machine']} | {o['successes']}/{o['episodes']} ({pct(o['wilson_ci95'][0])}-"
             f"{pct(o['wilson_ci95'][1])} %) | {len(o['only_here'])} | {len(o['only_main'])} |" for o in others]
    return ("## The same seeds in another precision\n\nCPUs without native bf16 (e.g. AVX2-only) run the policy in "
            "fp32. Same seeds, same torch seed; Wilson 95 % intervals.\n\n| precision | machine | success | solved "
            "only here | solved only above |\n|---|---|---|---|---|\n" + "\n".join(rows) + "\n\n")


def card_text(info: dict) -> str:
    e = info["eval"]
    lo, hi = e["wilson_ci95"]
    env, name = info["env"], info["name"]
    flags = " ".join(info["env_flags"])
    seeds = f"{e['seed']}-{e['seed'] + e['episodes'] - 1}"
    strip = f"\n![a successful held-out episode]({STRIP})\n" if info.get("strip") else ""
    reward = training_summary(info.get("online") or {})
    rows = "\n".join(f"| {r['seed']} | {'yes' if r['success'] else 'no'} | {r.get('first_success_step') or '–'} | "
                     + (f"{r['final_door_hinge']:.2f} |" if "final_door_hinge" in r else "– |")
                     for r in info["episodes"])
    return card_front_matter(info) + f"""

# {name}: goal-conditioned visual RL on Adroit {env['task']} (gcvrl_tdmpc)

A TD-MPC policy (`gcvrl_tdmpc` of lerobot_gcvrl, a LeRobot 0.6.1 extension) for the Adroit {env['task']} task:
it acts from a {env['image_size']} px camera view and a goal image, trained {reward} (configuration
{info['config'].split(' ')[0]}).

**Success: {pct(e['success_rate'])} % ({e['successes']}/{e['episodes']} held-out episodes, Wilson 95 % CI {pct(lo)}-{pct(hi)} %)**, measured {info['eval_date']} on {info['eval_machine']}.
{strip}
| | |
|---|---|
| task | {env['task']} (`--env.type=gcvrl_adroit`: {env['image_size']} px `{env['camera']}` view + goal image, {env['episode_length']} agent steps per episode, action repeat {env['action_repeat']}; success = {info['success_rule']}) |
| configuration | {info['config']} |
| agent steps | {info['agent_steps']} |
| training seed | {info['seed']} |
| eval | {e['episodes']} episodes on seeds {seeds} (held out: training episodes use seeds seed x 1000003 + i, the training loop's evals 100000 + i), MPPI on its mean, torch seeded with {e['seed']}; mean first success at agent step {e['mean_first_success_step'] if e['mean_first_success_step'] is not None else '–'} |
| eval success | {pct(e['success_rate'])} % ({e['successes']}/{e['episodes']}), Wilson 95 % CI {pct(lo)}-{pct(hi)} % |
| precision | {PRECISION_WORDS.get(e.get('precision', 'fp32'), e.get('precision'))} |
| shipped / evaluated | {info['eval_date']}, {info['eval_machine']} |
| checkpoint written | {info['checkpoint_date']}{f", after {info['train_wall_min']} min of training" if info.get('train_wall_min') else ''} |
| source checkpoint | `{info['source']}` |

Trained with:

```bash
{info['train_command']}
```

## Use

```bash
# success rate, per-episode JSON and videos (policy view | goal image at 224 px)
lerobot-gcvrl-eval --policy.path=policies/{name} {flags} --env.render_size=224 --episodes={e['episodes']} --seed={e['seed']}
# LeRobot's own evaluation
lerobot-eval --policy.path=policies/{name} --env.type=gcvrl_adroit {flags} --eval.n_episodes=10 --eval.batch_size=1
```

From the hub, `--policy.path=<user>/<repo>` instead (with `pip install lerobot_policy_gcvrl` so LeRobot finds the
`gcvrl_tdmpc` type). The env flags must be the ones above (the policy's input size).

Reproduce this card: `lerobot-gcvrl-ship-policy <checkpoint>/pretrained_model --name {name} --eval-episodes
{e['episodes']} --eval-seed {e['seed']}{' --also-fp32' if info.get('other_evals') else ''}` (re-evaluates with the same seeds and torch seed).

{other_evals_section(info)}## Per-episode results (`eval_info.json`)

| seed | success | first success (agent step) | final door hinge (rad) |
|---|---|---|---|
{rows}

## Files

LeRobot's pretrained_model layout: `config.json`, `model.safetensors`, `policy_preprocessor.json` +
`policy_preprocessor_step_*.safetensors`, `policy_postprocessor.json` + `policy_postprocessor_step_*.safetensors`,
`train_config.json` (the full training config); `eval_info.json` (the evaluation behind this card),
`ship_info.json` (the same numbers, machine-readable){', `success_strip.jpg`' if info.get('strip') else ''}.
"""


def other_eval(result: dict, main: dict, machine: str) -> dict:
    """A second eval of the same seeds (another precision): its success and the episodes only one of the two
    solved, so the card tells a real difference from a few flipped episodes."""
    mine = {e["seed"]: bool(e["success"]) for e in result["episodes"]}
    ref = {e["seed"]: bool(e["success"]) for e in main["episodes"]}
    k, n = sum(mine.values()), len(mine)
    return {"machine": machine, "precision": result["precision"], "episodes": n, "successes": k,
            "success_rate": k / n, "wilson_ci95": list(wilson_interval(k, n)), "avg_return": result["avg_return"],
            "only_here": sorted(s for s in mine if mine[s] and not ref.get(s)),
            "only_main": sorted(s for s in mine if ref.get(s) and not mine[s]),
            "successes_per_seed": {str(s): v for s, v in mine.items()}}


def ship_info(name: str, src: Path, train_cfg: dict, result: dict, episodes: int, seed: int, eval_dir: Path,
              has_strip: bool, train_command: str | None, machine: str | None, others: list[dict] = ()) -> dict:
    """ship_info.json (and the card's numbers): the env, the training run, the eval and each episode; `others`:
    the same seeds evaluated in another precision (ship --also-fp32)."""
    eps = result["episodes"]
    machine = machine or machine_description()
    successes = sum(bool(e["success"]) for e in eps)
    firsts = [e["first_success_step"] for e in eps if e["first_success_step"] is not None]
    env = env_config(train_cfg)
    stat = (src / "model.safetensors").stat()
    return {
        "name": name,
        "policy_type": "gcvrl_tdmpc",
        "env": {k: getattr(env, k) for k in ENV_FIELDS},
        "env_flags": env_flags(train_cfg),
        "success_rule": success_rule(env.task, env.success_threshold),
        "config": config_label(train_cfg.get("online")),
        "online": {k: (train_cfg.get("online") or {}).get(k) for k in
                   ("agent_steps", "bc_pretrain", "use_vip_reward", "use_sparse_reward", "demo_schedule")},
        "agent_steps": checkpoint_step(src),
        "seed": train_cfg.get("seed"),
        "train_wall_min": train_wall_min(src),
        "dataset_repo_id": (train_cfg.get("dataset") or {}).get("repo_id"),
        "train_command": train_command or command_of(src, train_cfg),
        "source": str(src.resolve()),
        "checkpoint_date": dt.datetime.fromtimestamp(stat.st_mtime, dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "eval_date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "eval_machine": machine,
        "eval": {"episodes": episodes, "successes": successes, "success_rate": successes / episodes,
                 "wilson_ci95": list(wilson_interval(successes, episodes)), "seed": seed,
                 "mean_first_success_step": round(sum(firsts) / len(firsts), 1) if firsts else None,
                 "avg_return": result["avg_return"], "eval_s": round(result["eval_s"], 1),
                 "precision": result.get("precision", "fp32"),
                 "videos_dir": str(Path(eval_dir).resolve() / "videos") if result["videos"] else None},
        "strip": STRIP if has_strip else None,
        "other_evals": [other_eval(o, result, machine) for o in others],
        "episodes": [{k: v for k, v in e.items() if k != "video"} for e in eps],
    }

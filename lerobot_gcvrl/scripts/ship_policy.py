"""`lerobot-gcvrl-ship-policy`: ship a trained checkpoint as `policies/<name>/` with a card, and push it to the hub.

    lerobot-gcvrl-ship-policy <run>/checkpoints/<step>/pretrained_model --name door_d_balanced [--eval-episodes 20]
    lerobot-gcvrl-ship-policy policies/door_d_balanced --push-to-hub --repo-id <user>/gcvrl_door_d_balanced
    lerobot-gcvrl-ship-policy <...>/pretrained_model --name door_d_balanced --push-to-hub --repo-id <user>/<name>

Shipping copies LeRobot's pretrained_model files (config.json, model.safetensors, policy_preprocessor*/
policy_postprocessor* files, train_config.json) into a hidden temp folder beside the destination, evaluates that
copy on held-out seeds (default 200000 + i: training episodes use seeds seed * 1000003 + i and the training loop's
evals 100000 + i, so neither picked this checkpoint), writes the card README.md (task, configuration, agent steps,
seed, success with a Wilson 95 % interval, date, machine, the training command), eval_info.json (per episode),
ship_info.json (the same numbers and the env flags both eval CLIs need) and success_strip.jpg (frames of a
successful episode), then renames the folder into place. A failure at any point leaves no folder (or the previous
one, with --force) behind. Eval videos (>= 224 px, policy view | goal image) go to --eval-dir, outside the repo.

The shipped folder loads in `lerobot-gcvrl-eval --policy.path=policies/<name>` and LeRobot's
`lerobot-eval --policy.path=policies/<name> --env.type=gcvrl_adroit ...` (the card gives both commands).

`--push-to-hub` uploads through LeRobot's own policy push, as `lerobot-train --policy.push_to_hub=true` does:
`policy.push_model_to_hub(train_config)` (config.json, model.safetensors, train_config.json and the card, here
the shipped README.md with LeRobot's card metadata) then `preprocessor.push_to_hub` / `postprocessor.push_to_hub`.
Hub access is checked before anything is copied, evaluated or uploaded: offline (HF_HUB_OFFLINE), logged out or an
unreachable hub is one error and nothing is written, locally or on the hub. The local folder is only read.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import re
import shutil
import socket
import sys
from pathlib import Path

HELD_OUT_SEED = 200_000
REPO_ROOT = Path(__file__).resolve().parents[2]
COPIED = ("config.json", "model.safetensors", "train_config.json")
COPIED_GLOBS = ("policy_preprocessor*.json", "policy_preprocessor*.safetensors",
                "policy_postprocessor*.json", "policy_postprocessor*.safetensors")
SHIP_INFO, EVAL_INFO, CARD, STRIP = "ship_info.json", "eval_info.json", "README.md", "success_strip.jpg"
# The paper's Fig. 3 configurations (configs/make_configs.py), recognised from the checkpoint's --online flags.
CONFIGS = {
    "(a) sparse TD-MPC": dict(bc_pretrain=False, use_vip_reward=False, use_sparse_reward=True, demo_schedule="none"),
    "(b) + BC pre-training": dict(bc_pretrain=True, use_vip_reward=False, use_sparse_reward=True,
                                  demo_schedule="none"),
    "(c) + VIP reward": dict(bc_pretrain=True, use_vip_reward=True, use_sparse_reward=True, demo_schedule="none"),
    "(d) BC + VIP + sparse reward + balanced sampling": dict(bc_pretrain=True, use_vip_reward=True,
                                                             use_sparse_reward=True, demo_schedule="linear"),
    "(e) (d) without the sparse reward": dict(bc_pretrain=True, use_vip_reward=True, use_sparse_reward=False,
                                              demo_schedule="linear"),
}
SUCCESS_RULES = {("door", "modem"): "door hinge >= 1.0 rad", ("door", "gymnasium"): "door hinge >= 1.35 rad",
                 ("hammer", "modem"): "nail <= 0.02 m from home", ("hammer", "gymnasium"): "nail <= 0.01 m from home",
                 ("pen", "modem"): "pen orientation within the target's", ("pen", "gymnasium"):
                 "pen orientation within the target's"}
ENV_FIELDS = ("task", "image_size", "camera", "action_repeat", "episode_length", "success_threshold", "goal_image",
              "hide_target")


class ShipError(RuntimeError):
    """The policy could not be shipped or pushed; the message says why and what to do."""


# ------------------------------------------------------------------------------------------------ numbers
def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score 95 % interval of a binomial proportion (what the README's results use)."""
    if n <= 0:
        raise ValueError("n must be >= 1")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _pct(x: float) -> str:
    return f"{100 * x:.1f}".rstrip("0").rstrip(".")


# ------------------------------------------------------------------------------------------------ source
def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ShipError(f"{path} is damaged (not valid JSON: {exc}).") from exc


def check_source(src: Path) -> dict:
    """The checkpoint's pretrained_model folder must hold a finite gcvrl_tdmpc policy, its processors and the
    train config (the env it was trained in). Returns train_config.json."""
    if not src.is_dir():
        raise ShipError(f"{src} is not a folder: give a checkpoint's pretrained_model folder "
                        "(<run>/checkpoints/<step>/pretrained_model).")
    missing = [f for f in COPIED if not (src / f).is_file()]
    missing += [g for g in ("policy_preprocessor.json", "policy_postprocessor.json") if not (src / g).is_file()]
    if missing:
        raise ShipError(f"{src} is not a lerobot-gcvrl-train pretrained_model folder: {', '.join(missing)} missing.")
    cfg = _read_json(src / "config.json")
    if cfg.get("type") != "gcvrl_tdmpc":
        raise ShipError(f"{src / 'config.json'} is a {cfg.get('type')!r} policy, not gcvrl_tdmpc.")
    train_cfg = _read_json(src / "train_config.json")
    if (train_cfg.get("env") or {}).get("type") != "gcvrl_adroit":
        raise ShipError(f"{src / 'train_config.json'} has no gcvrl_adroit env: cannot tell which task to "
                        "evaluate the policy on.")
    from safetensors import SafetensorError, safe_open

    for path in sorted(src.glob("*.safetensors")):
        try:
            with safe_open(str(path), framework="pt") as f:
                bad = [k for k in f.keys() if f.get_tensor(k).is_floating_point()
                       and not f.get_tensor(k).isfinite().all()]
        except (SafetensorError, OSError, RuntimeError) as exc:
            raise ShipError(f"{path} is damaged (not a readable safetensors file: {exc}).") from exc
        if bad:
            raise ShipError(f"{path}: {len(bad)} tensors hold NaN/inf (e.g. {bad[:3]}); not shipping it.")
    return train_cfg


def _checkpoint_step(src: Path) -> int | None:
    """Agent steps of the checkpoint: training_state/ beside pretrained_model (online_state.json, else LeRobot's
    training_step.json), else the checkpoint folder's name."""
    state = src.parent / "training_state"
    for name, key in (("online_state.json", "step"), ("training_step.json", "step")):
        if (state / name).is_file():
            try:
                return int(json.loads((state / name).read_text())[key])
            except (OSError, ValueError, KeyError, json.JSONDecodeError):
                pass
    name = src.resolve().parent.name
    return int(name) if name.isdigit() else None


def _train_wall_min(src: Path) -> float | None:
    try:
        return round(json.loads((src.parent / "training_state" / "online_state.json").read_text())["wall_s"] / 60, 1)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _config_label(online: dict | None) -> str:
    if not online:
        return "offline (lerobot-train, no --online phase)"
    for label, flags in CONFIGS.items():
        if all(online.get(k) == v for k, v in flags.items()):
            return label
    return "custom (" + ", ".join(f"{k}={online.get(k)}" for k in CONFIGS["(a) sparse TD-MPC"]) + ")"


def _train_command(src: Path, train_cfg: dict) -> str:
    """The command that trained the checkpoint. A sweep cell's log (<sweep>/logs/<task>_<config>_seed_<n>.log beside
    <sweep>/runs/<task>/<config>/seed_<n>) holds one `$ <command>` line per start: the first trained it, later ones
    resumed it. Otherwise: the equivalent rerun of its train_config.json."""
    out = train_cfg.get("output_dir")
    if out:
        run = Path(out)
        if len(run.parts) >= 5 and run.parts[-4] == "runs" and run.name.startswith("seed_"):
            log = run.parents[3] / "logs" / f"{run.parts[-3]}_{run.parts[-2]}_{run.name}.log"
            try:
                cmds = [line[2:].strip() for line in log.read_text(errors="replace").splitlines()
                        if line.startswith("$ ")]
            except OSError:
                cmds = []
            if cmds:
                tidy = [re.sub(r"^(nice -n -?\d+ )?\S*python\S* -m lerobot_gcvrl\.scripts\.train\b",
                               "lerobot-gcvrl-train", c).replace(f"{REPO_ROOT}/", "") for c in cmds]
                resumes = sum("--resume=true" in c for c in tidy[1:])  # other repeats: restarts that failed
                more = f"\n# then resumed {resumes}x with --resume=true (log: {log})" if resumes else ""
                return tidy[0] + more
    return (f"lerobot-gcvrl-train --config_path={src}/train_config.json --output_dir=<new folder>\n"
            "# (the run's own command was not found; this reruns its exact config)")


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = ""
    try:
        import torch

        if torch.cuda.is_available():
            gpu = f", GPU {torch.cuda.get_device_name(0)}"
    except Exception:  # pragma: no cover
        pass
    return f"{socket.gethostname()}: {os.cpu_count()} cores {cpu}{gpu or ', no GPU'}, {platform.system()} " \
           f"{platform.machine()}"


def _env_config(train_cfg: dict, render_size: int | None = None):
    from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig

    env = train_cfg["env"]
    return GCVRLAdroitEnvConfig(**{k: env[k] for k in ENV_FIELDS if k in env}, render_size=render_size)


def env_flags(train_cfg: dict) -> list[str]:
    """--env.* flags that rebuild the training env in both eval CLIs (task and image size always, the rest when
    they differ from the defaults)."""
    from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig

    env = _env_config(train_cfg)
    default = GCVRLAdroitEnvConfig(task=env.task)
    flags = [f"--env.task={env.task}", f"--env.image_size={env.image_size}"]
    for k in ENV_FIELDS[2:]:
        if getattr(env, k) != getattr(default, k):
            value = getattr(env, k)
            flags.append(f"--env.{k}={str(value).lower() if isinstance(value, bool) else value}")
    return flags


# ------------------------------------------------------------------------------------------------ evaluation
def evaluate_folder(folder: Path, train_cfg: dict, episodes: int, seed: int, eval_dir: Path, videos: int,
                    video_size: int, batch: int, device: str | None = None) -> dict:
    """lerobot-gcvrl-eval's evaluation of the policy in `folder` (same loading, same rollout code), with episodes
    planned `batch` at a time and torch seeded, so the same call gives the same numbers."""
    import gymnasium as gym
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies import make_policy, make_pre_post_processors

    import lerobot_gcvrl  # noqa: F401
    from lerobot_gcvrl.online.rollout import PolicyActor, evaluate

    overrides = [f"--device={device}"] if device else []
    policy_cfg = PreTrainedConfig.from_pretrained(folder, cli_overrides=overrides)
    policy_cfg.pretrained_path = Path(folder)
    plain_env = _env_config(train_cfg)
    policy = make_policy(policy_cfg, env_cfg=plain_env)
    pre, post = make_pre_post_processors(policy_cfg, pretrained_path=folder)
    size = max(video_size, plain_env.image_size) if videos else None
    envs = [gym.make(plain_env.gym_id, disable_env_checker=True, **_env_config(train_cfg, size).gym_kwargs)
            for _ in range(max(1, min(batch or episodes, episodes)))]
    torch.manual_seed(seed)
    try:
        return evaluate(envs, PolicyActor(policy, pre, post), episodes, seed, eval_dir, videos, desc="ship eval")
    finally:
        for env in envs:
            env.close()


def success_strip(video: Path, out: Path, n_frames: int = 6, height: int = 160) -> Path | None:
    """A JPEG strip of `n_frames` frames (policy view, the last one at the first success) of a success video,
    followed by the goal image, labelled with the agent step."""
    import av
    import numpy as np
    from PIL import Image, ImageDraw

    with av.open(str(video)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    if not frames:
        return None
    w = frames[0].shape[1] // 2
    idx = np.linspace(0, len(frames) - 1, n_frames).round().astype(int)
    tiles = [(frames[i][:, :w], f"t={i}") for i in idx] + [(frames[0][:, w:], "goal")]
    scale = height / frames[0].shape[0]
    width = max(1, round(w * scale))
    strip = Image.new("RGB", (width * len(tiles), height))
    for j, (tile, label) in enumerate(tiles):
        img = Image.fromarray(tile).resize((width, height), Image.BILINEAR)
        draw = ImageDraw.Draw(img)
        draw.rectangle((0, 0, 7 * len(label) + 6, 14), fill=(0, 0, 0))
        draw.text((3, 2), label, fill=(255, 255, 255))
        strip.paste(img, (j * width, 0))
    tmp = out.with_name(f".{out.name}.tmp")
    strip.save(tmp, format="JPEG", quality=85)
    os.replace(tmp, out)
    return out


# ------------------------------------------------------------------------------------------------ card
def _card_front_matter(info: dict) -> str:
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


def _training_summary(online: dict) -> str:
    """What the policy learned from, in words: demos or not, and its online rewards."""
    demos = "from five demonstrations" if online.get("bc_pretrain") or online.get("demo_schedule") != "none" \
        else "without demonstrations"
    rewards = [r for r, on in (("a VIP goal-image reward", online.get("use_vip_reward")),
                               ("the sparse success reward", online.get("use_sparse_reward"))) if on]
    return f"{demos} with {' + '.join(rewards) or 'no online reward'}, no hand-written dense reward"


def card_text(info: dict) -> str:
    e = info["eval"]
    lo, hi = e["wilson_ci95"]
    env, name = info["env"], info["name"]
    flags = " ".join(info["env_flags"])
    seeds = f"{e['seed']}-{e['seed'] + e['episodes'] - 1}"
    strip = f"\n![a successful held-out episode]({STRIP})\n" if info.get("strip") else ""
    reward = _training_summary(info.get("online") or {})
    rows = "\n".join(f"| {r['seed']} | {'yes' if r['success'] else 'no'} | {r.get('first_success_step') or '–'} | "
                     + (f"{r['final_door_hinge']:.2f} |" if "final_door_hinge" in r else "– |")
                     for r in info["episodes"])
    return _card_front_matter(info) + f"""

# {name}: goal-conditioned visual RL on Adroit {env['task']} (gcvrl_tdmpc)

A TD-MPC policy (`gcvrl_tdmpc` of lerobot_gcvrl, a LeRobot 0.6.1 extension) for the Adroit {env['task']} task:
it acts from a {env['image_size']} px camera view and a goal image, trained {reward} (configuration
{info['config'].split(' ')[0]}).

**Success: {_pct(e['success_rate'])} % ({e['successes']}/{e['episodes']} held-out episodes, Wilson 95 % CI {_pct(lo)}-{_pct(hi)} %)**, measured {info['eval_date']} on {info['eval_machine']}.
{strip}
| | |
|---|---|
| task | {env['task']} (`--env.type=gcvrl_adroit`: {env['image_size']} px `{env['camera']}` view + goal image, {env['episode_length']} agent steps per episode, action repeat {env['action_repeat']}; success = {info['success_rule']}) |
| configuration | {info['config']} |
| agent steps | {info['agent_steps']} |
| training seed | {info['seed']} |
| eval | {e['episodes']} episodes on seeds {seeds} (held out: training episodes use seeds seed x 1000003 + i, the training loop's evals 100000 + i), MPPI on its mean, torch seeded with {e['seed']}; mean first success at agent step {e['mean_first_success_step'] if e['mean_first_success_step'] is not None else '–'} |
| eval success | {_pct(e['success_rate'])} % ({e['successes']}/{e['episodes']}), Wilson 95 % CI {_pct(lo)}-{_pct(hi)} % |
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
{e['episodes']} --eval-seed {e['seed']}` (re-evaluates with the same seeds and torch seed).

## Per-episode results (`eval_info.json`)

| seed | success | first success (agent step) | final door hinge (rad) |
|---|---|---|---|
{rows}

## Files

LeRobot's pretrained_model layout: `config.json`, `model.safetensors`, `policy_preprocessor.json` +
`policy_preprocessor_step_*.safetensors`, `policy_postprocessor.json` + `policy_postprocessor_step_*.safetensors`,
`train_config.json` (the full training config); `eval_info.json` (the evaluation behind this card),
`ship_info.json` (the same numbers, machine-readable){', `success_strip.jpg`' if info.get('strip') else ''}.
"""


# ------------------------------------------------------------------------------------------------ ship
def _ship_info(name: str, src: Path, train_cfg: dict, result: dict, episodes: int, seed: int, eval_dir: Path,
               has_strip: bool, train_command: str | None, machine: str | None) -> dict:
    """ship_info.json (and the card's numbers): the env, the training run, the eval and each episode."""
    eps = result["episodes"]
    successes = sum(bool(e["success"]) for e in eps)
    firsts = [e["first_success_step"] for e in eps if e["first_success_step"] is not None]
    env = _env_config(train_cfg)
    stat = (src / "model.safetensors").stat()
    return {
        "name": name,
        "policy_type": "gcvrl_tdmpc",
        "env": {k: getattr(env, k) for k in ENV_FIELDS},
        "env_flags": env_flags(train_cfg),
        "success_rule": SUCCESS_RULES.get((env.task, env.success_threshold), env.success_threshold),
        "config": _config_label(train_cfg.get("online")),
        "online": {k: (train_cfg.get("online") or {}).get(k) for k in
                   ("agent_steps", "bc_pretrain", "use_vip_reward", "use_sparse_reward", "demo_schedule")},
        "agent_steps": _checkpoint_step(src),
        "seed": train_cfg.get("seed"),
        "train_wall_min": _train_wall_min(src),
        "dataset_repo_id": (train_cfg.get("dataset") or {}).get("repo_id"),
        "train_command": train_command or _train_command(src, train_cfg),
        "source": str(src.resolve()),
        "checkpoint_date": dt.datetime.fromtimestamp(stat.st_mtime, dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "eval_date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "eval_machine": machine or machine_description(),
        "eval": {"episodes": episodes, "successes": successes, "success_rate": successes / episodes,
                 "wilson_ci95": list(wilson_interval(successes, episodes)), "seed": seed,
                 "mean_first_success_step": round(sum(firsts) / len(firsts), 1) if firsts else None,
                 "avg_return": result["avg_return"], "eval_s": round(result["eval_s"], 1),
                 "videos_dir": str(Path(eval_dir).resolve() / "videos") if result["videos"] else None},
        "strip": STRIP if has_strip else None,
        "episodes": [{k: v for k, v in e.items() if k != "video"} for e in eps],
    }


def ship(src: Path, name: str, policies_dir: Path, episodes: int, seed: int, eval_dir: Path, videos: int | None,
         video_size: int, batch: int, force: bool, device: str | None = None, train_command: str | None = None,
         machine: str | None = None) -> Path:
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise ShipError(f"--name must be letters, digits, '_', '-' or '.', got {name!r}.")
    if episodes < 1:
        raise ShipError(f"--eval-episodes must be >= 1, got {episodes}.")
    src = Path(src)
    train_cfg = check_source(src)
    dest = Path(policies_dir) / name
    if dest.resolve() == src.resolve():
        raise ShipError(f"{src} is already the shipped folder {dest}.")
    if dest.exists() and not force:
        raise ShipError(f"{dest} exists: pass --force to replace it (the old folder stays until the new one is "
                        "complete).")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.parent / f".tmp_{name}"
    old = dest.parent / f".old_{name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        tmp.mkdir()
        files = [src / f for f in COPIED] + sorted({p for g in COPIED_GLOBS for p in src.glob(g)})
        for f in files:
            shutil.copyfile(f, tmp / f.name)
            os.chmod(tmp / f.name, 0o644)
        videos = episodes if videos is None else videos
        print(f"Evaluating {src} on {episodes} held-out episodes (seeds {seed}-{seed + episodes - 1}) ...",
              flush=True)
        result = evaluate_folder(tmp, train_cfg, episodes, seed, Path(eval_dir), videos, video_size, batch, device)
        eps = result["episodes"]
        strip = None
        success_video = next((e["video"] for e in eps if e["success"] and e.get("video")), None)
        if success_video:
            strip = success_strip(Path(success_video), tmp / STRIP)
        info = _ship_info(name, src, train_cfg, result, episodes, seed, Path(eval_dir), strip is not None,
                          train_command, machine)
        (tmp / EVAL_INFO).write_text(json.dumps({**{k: v for k, v in result.items() if k != "videos"},
                                                 "episodes": info["episodes"]}, indent=2) + "\n")
        (tmp / SHIP_INFO).write_text(json.dumps({k: v for k, v in info.items() if k != "episodes"}, indent=2) + "\n")
        (tmp / CARD).write_text(card_text(info))
        if dest.exists():
            if old.exists():
                shutil.rmtree(old)
            os.rename(dest, old)
        os.replace(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not dest.exists():
            os.rename(old, dest)
        raise
    shutil.rmtree(old, ignore_errors=True)
    e = info["eval"]
    print(f"Shipped {dest}: success {_pct(e['success_rate'])} % ({e['successes']}/{episodes}, Wilson 95 % CI "
          f"{_pct(e['wilson_ci95'][0])}-{_pct(e['wilson_ci95'][1])} %), {info['agent_steps']} agent steps, seed "
          f"{info['seed']}. Card: {dest / CARD}" + (f"; eval videos: {e['videos_dir']}" if e["videos_dir"] else ""))
    return dest


# ------------------------------------------------------------------------------------------------ push
def push(folder: Path, repo_id: str, private: bool = False) -> str:
    """Push a shipped folder with LeRobot's policy push (what lerobot-train does with --policy.push_to_hub=true)."""
    from huggingface_hub import ModelCard, constants
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies import make_pre_post_processors
    from lerobot.policies.factory import get_policy_class

    import lerobot_gcvrl  # noqa: F401
    from lerobot_gcvrl.online.configuration import GCVRLTrainConfig

    folder = Path(folder)
    if not (folder / CARD).is_file() or not (folder / SHIP_INFO).is_file():
        raise ShipError(f"{folder} is not a shipped policy folder (no {CARD} / {SHIP_INFO}): ship it first with "
                        f"lerobot-gcvrl-ship-policy <checkpoint>/pretrained_model --name <name>.")
    card_md = (folder / CARD).read_text()
    cfg = PreTrainedConfig.from_pretrained(folder)
    cfg.pretrained_path = folder
    policy = get_policy_class(cfg.type).from_pretrained(folder)
    policy.config.repo_id, policy.config.private, policy.config.push_to_hub = repo_id, private, True
    train_cfg = GCVRLTrainConfig.from_pretrained(folder)
    train_cfg.policy = policy.config
    pre, post = make_pre_post_processors(cfg, pretrained_path=folder)

    def shipped_card(*_args, **_kwargs) -> ModelCard:  # LeRobot's card step, with our card as its content
        card = ModelCard(card_md)
        card.validate()
        return card

    policy.generate_model_card = shipped_card
    try:
        policy.push_model_to_hub(train_cfg)
        pre.push_to_hub(repo_id)
        post.push_to_hub(repo_id)
    except Exception as exc:
        raise ShipError(f"Pushing {folder} to {repo_id} failed part-way ({type(exc).__name__}: {exc}). The local "
                        "folder is unchanged; rerun the same command to retry (it overwrites the same files).") from exc
    return f"{constants.ENDPOINT}/{repo_id}"


def _check_push(repo_id: str | None) -> None:
    from lerobot_gcvrl.demos.hub import HubPushError, _check_hub_access

    if not repo_id or repo_id.count("/") != 1 or not all(repo_id.split("/")):
        raise ShipError(f"--push-to-hub needs --repo-id <user or org>/<name>, got {repo_id!r}.")
    try:
        _check_hub_access(repo_id)
    except HubPushError as exc:
        raise ShipError(f"{exc} Nothing was shipped or uploaded.") from exc


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="lerobot-gcvrl-ship-policy", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", type=Path, help="<run>/checkpoints/<step>/pretrained_model (or, with --push-to-hub "
                                             "and no --name, an already shipped policies/<name> folder)")
    p.add_argument("--name", help="folder name under --policies-dir, e.g. door_d_balanced")
    p.add_argument("--policies-dir", type=Path, default=Path("policies"))
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--eval-seed", type=int, default=HELD_OUT_SEED, help="episode i uses seed eval_seed + i")
    p.add_argument("--eval-dir", type=Path, default=None, help="eval videos and JSON (default outputs/ship/<name>)")
    p.add_argument("--videos", type=int, default=None, help="episodes recorded as mp4 (default: all)")
    p.add_argument("--video-size", type=int, default=224, help="px of the eval videos (rendered from the same "
                                                               "states as the policy's view)")
    p.add_argument("--eval-batch", type=int, default=10, help="episodes planned at once (0 = all)")
    p.add_argument("--device", default=None, help="override the policy's device (cpu, cuda)")
    p.add_argument("--train-command", default=None, help="the command that trained it, for the card (default: "
                                                         "found in the sweep's job log)")
    p.add_argument("--machine", default=None, help="machine description for the card (default: this machine)")
    p.add_argument("--force", action="store_true", help="replace an existing policies/<name>")
    p.add_argument("--push-to-hub", action="store_true", help="also push it with LeRobot's policy push")
    p.add_argument("--repo-id", default=None, help="<user or org>/<name> on the hub")
    p.add_argument("--private", action="store_true", help="create the hub repo as private")
    a = p.parse_args(argv)
    try:
        if a.push_to_hub:
            _check_push(a.repo_id)
        elif a.repo_id:
            raise ShipError("--repo-id is only used with --push-to-hub.")
        if a.name is None:
            if not a.push_to_hub:
                raise ShipError("Give --name <folder name under policies/> (e.g. --name door_d_balanced).")
            folder = a.source
        else:
            torch_threads()
            folder = ship(a.source, a.name, a.policies_dir, a.eval_episodes, a.eval_seed,
                          a.eval_dir or Path("outputs/ship") / a.name, a.videos, a.video_size, a.eval_batch,
                          a.force, a.device, a.train_command, a.machine)
        if a.push_to_hub:
            url = push(folder, a.repo_id, a.private)
            print(f"Pushed {folder} to {url}")
    except ShipError as exc:
        print(f"lerobot-gcvrl-ship-policy: error: {exc}", file=sys.stderr, flush=True)
        return 1
    return 0


def torch_threads() -> None:
    import torch

    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1") or 1))


def cli() -> None:
    from lerobot.utils.utils import init_logging

    init_logging()
    sys.exit(main())


if __name__ == "__main__":
    cli()

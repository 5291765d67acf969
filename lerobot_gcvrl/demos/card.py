"""Dataset card (README.md, the hub's dataset-card form) of a demo dataset, built from its meta/gcvrl_demos.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from lerobot_gcvrl.demos.features import GOAL_KEY, IMAGE_KEY, META_FILE, SIM_STATE_KEY, STATE_KEY
from lerobot_gcvrl.features import ACTION_KEY, EPISODE_INDEX_KEY, INDEX_KEY, SUCCESS_KEY

TAGS = ["LeRobot", "adroit", "dexterous-manipulation", "goal-conditioned", "gcvrl", "mujoco"]

_SIM_STATE_TEXT = {
    "door": "`frame.body_pos` is the door frame position (drawn at reset).",
    "hammer": "`nail_board.body_pos` is the nail board position (its height is drawn at reset).",
    "pen": "`target.body_quat` is the target pen orientation (drawn at reset).",
}

# The bias paragraph of the first pen recording (the probe's expert, one try per seed), for metadata without the
# per-seed failures (meta "failed_episodes"); newer recordings get _pen_bias_text's, measured from the seeds.
PEN_DRIFT = ("After success the pen may drift out of the success region before the episode ends (success is sticky, "
             "as in MoDem).")
PEN_BIAS = (
    "**Bias of the pen demos.** The expert reaches only targets that need less than about 90 degrees of rotation "
    "(initial pen/target axis dot > 0); seeds with larger rotations fail and are skipped (listed under failed "
    "seeds). The kept demos' targets are therefore biased toward smaller rotations than the task's distribution. "
    + PEN_DRIFT
)


# MoDem's released demos (5 per task, human-derived), measured from their imports in datasets/gcvrl_adroit_<task>_modem
# (read_demo_stats): first success (1-based agent step) and mean |a_t - a_{t-1}|.
MODEM_REFERENCE = {
    "door": ("81-97 of 100", 0.094),
    "hammer": ("111-120 of 125", 0.098),
    "pen": ("11-22 of 50", 0.042),
}


def action_smoothness(actions) -> float | None:
    """Mean |a_t - a_{t-1}| over an episode's consecutive actions and all action dimensions (None if < 2 actions)."""
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"actions must be (T, action_dim), got shape {a.shape}.")
    return float(np.abs(np.diff(a, axis=0)).mean()) if len(a) >= 2 else None


def demo_stats(actions, success, episode_index) -> list[dict]:
    """Per episode (in episode-index order): length, first success (1-based agent step, None if never) and action
    smoothness, from per-frame arrays in dataset order."""
    actions = np.asarray(actions, dtype=np.float64)
    success = np.asarray(success, dtype=bool).reshape(-1)
    episode_index = np.asarray(episode_index).reshape(-1)
    if not len(actions) == len(success) == len(episode_index):
        raise ValueError(f"{len(actions)} actions, {len(success)} success flags and {len(episode_index)} episode "
                         "indices: expected one of each per frame.")
    out = []
    for ep in np.unique(episode_index):
        rows = np.flatnonzero(episode_index == ep)
        hits = np.flatnonzero(success[rows])
        out.append({"episode_index": int(ep), "length": len(rows),
                    "first_success": int(hits[0]) + 1 if len(hits) else None,
                    "action_smoothness": action_smoothness(actions[rows])})
    return out


def read_demo_stats(root) -> list[dict]:
    """demo_stats of the LeRobotDataset at `root`, read from its parquet files."""
    import pandas as pd  # lazy: pandas takes ~0.5 s to import, and only refresh_card reads the parquet files

    files = sorted((Path(root) / "data").glob("*/*.parquet"))
    if not files:
        raise FileNotFoundError(f"No parquet files under {Path(root) / 'data'}.")
    columns = [INDEX_KEY, EPISODE_INDEX_KEY, ACTION_KEY, SUCCESS_KEY]
    df = pd.concat([pd.read_parquet(f, columns=columns) for f in files]).sort_values(INDEX_KEY)
    success = np.array([bool(np.asarray(x).reshape(-1)[0]) for x in df[SUCCESS_KEY]])
    return demo_stats(np.stack(df[ACTION_KEY].to_numpy()), success, df[EPISODE_INDEX_KEY].to_numpy())


def _character_text(task: str, eps: list[dict]) -> list[str]:
    """What the demos are like: when they first succeed and how smooth their actions are, against MoDem's."""
    firsts = [e["first_success"] for e in eps if e["first_success"] is not None]
    smooth = [e["action_smoothness"] for e in eps if e["action_smoothness"] is not None]
    length = max(e["length"] for e in eps)
    lines = ["", "## What the demos are like", ""]
    if firsts:
        lines.append(f"- first success at agent steps {min(firsts)}-{max(firsts)} of {length} "
                     f"({100 * min(firsts) / length:.0f}-{100 * max(firsts) / length:.0f} % into the episode)"
                     + (f"; {len(eps) - len(firsts)} episode(s) never succeed" if len(firsts) < len(eps) else ""))
    if smooth:
        lines.append(f"- action smoothness, mean `|a_t - a_{{t-1}}|` over consecutive actions and action dimensions "
                     f"(actions in [-1, 1]): {min(smooth):.3f}-{max(smooth):.3f} per episode, "
                     f"mean {np.mean(smooth):.3f}")
    if task in MODEM_REFERENCE and not all(e.get("source") == "modem" for e in eps):  # a MoDem set itself
        first, sm = MODEM_REFERENCE[task]
        lines.append(f"- for reference, MoDem's released human-derived {task} demos (datasets/gcvrl_adroit_{task}_modem) "
                     f"first succeed at agent steps {first} and have mean `|a_t - a_{{t-1}}|` of {sm:.3f}")
    return lines


def pen_target_angle(initial_dot: float) -> float:
    """Rotation a pen target needs, in degrees: the angle between the pen's axis at reset and the target axis."""
    return float(np.degrees(np.arccos(np.clip(initial_dot, -1.0, 1.0))))


def _pen_cost_text(cost: dict) -> str:
    """The pen planning reward in words, from the expert's cost weights (experts.costs.PEN_COST_DEFAULTS keys)."""
    from lerobot_gcvrl.experts.costs import PEN_COST_DEFAULTS  # lazy: experts/ imports MuJoCo; a card needs no sim

    w = {**PEN_COST_DEFAULTS, **(cost or {})}
    terms = [f"-{w['dist']:g} dist", f"- {w['dist_hinge']:g} max(dist - {w['hinge_at']:g}, 0)"]
    if w["dist_xy"]:
        terms.append(f"- {w['dist_xy']:g} dist_xy")
    goal = "dot" if not w["waypoint_deg"] else "dot_w"
    if w["dot"]:
        terms.append(f"+ {w['dot']:g} {goal}")
    if w["angle"]:
        terms.append(f"- {w['angle']:g} arccos({goal})")
    if w["vel"]:
        terms.append(f"- {w['vel']:g} |v_pen|")
    if w["lin_vel"]:
        terms.append(f"- {w['lin_vel']:g} |v_pen,linear|")
    terms.append(f"- {w['low']:g} [pen_z < {w['low_z']:g}]")
    text = "gymnasium's dense pen reward plus shaping " + " ".join(terms)
    if w["dist_xy"]:
        text += " (dist_xy: the horizontal part of dist, so that the pen turns about its centre)"
    if w["waypoint_deg"]:
        text += (f" (dot_w: the pen axis' dot with a waypoint axis {w['waypoint_deg']:g} degrees along the great "
                 "circle from the pen's axis at the start of each plan toward the target, or the target itself when "
                 "it is closer)")
    return text


def _pen_target_words(e: dict) -> str:
    """'113 deg' or, with the target's direction recorded, '113 deg, target azimuth +133 deg'."""
    text = f"{pen_target_angle(e['initial_progress']['pen_orien']):.0f} deg"
    if "target_direction" in e:
        text += f", target azimuth {e['target_direction']['azimuth_deg']:+.0f} deg"
    return text


def _pen_bias_text(meta: dict) -> str:
    """Why the kept pen targets are not the task's distribution: each skipped seed's target and what its tries did
    (the first recording's fixed paragraph when the metadata lacks the per-seed failures)."""
    failed = [f for f in meta.get("failed_episodes", []) if "pen_orien" in f.get("initial_progress", {})]
    if not failed:
        return PEN_BIAS
    tries = meta.get("expert_tries", 1)
    per = []
    for f in failed:
        runs = f.get("failed_tries") or [{"pen_dropped": f.get("aborted", False), "steps": f.get("length")}]
        dropped = [i + 1 for i, r in enumerate(runs) if r.get("pen_dropped")]
        outcome = (f"{len(runs)} tr{'y' if len(runs) == 1 else 'ies'}, never within the success region"
                   + (f"; pen dropped on tr{'y' if len(dropped) == 1 else 'ies'} "
                      + ", ".join(map(str, dropped)) if dropped else ""))
        per.append(f"seed {f['seed']}: {_pen_target_words(f)} ({outcome})")
    return ("**Bias of the pen demos.** Seeds are tried in order and only successful ones are kept, so the demos' "
            "targets are those this expert solves, not a draw from the task's distribution. Skipped seeds "
            f"({'up to ' + str(tries) + ' planner tries each' if tries > 1 else 'one try each'}; target azimuth: "
            "the target axis' direction about the vertical, 0 = the pen's axis at reset, positive = its +x end "
            "toward the fingertips): " + "; ".join(per) + ". " + PEN_DRIFT)


def _pen_coverage_text(meta: dict, eps: list[dict]) -> str | None:
    """Which target rotations the pen demos cover, from each episode's initial axis dot (None without it)."""
    rows = [e for e in eps if "pen_orien" in e.get("initial_progress", {})]
    if not rows:
        return None
    angles = [pen_target_angle(e["initial_progress"]["pen_orien"]) for e in rows]
    per = ", ".join(f"seed {e.get('seed')}: {_pen_target_words(e)} ("
                    + (f"first success at step {e['first_success']}" if e.get("first_success") else "never succeeds")
                    + ")" for e in rows)
    beyond = sum(a > 90 for a in angles)
    return (f"**Target rotations covered.** The demos' targets need {min(angles):.0f}-{max(angles):.0f} degrees of "
            f"rotation (angle between the pen's axis at reset and the target axis), {beyond} of {len(rows)} beyond "
            f"90 degrees: {per}. The task draws targets needing about 30-145 degrees (target euler x, y ~ "
            "U[-1, 1] rad; seeds 100-119 span 34-143 degrees, 8 of 20 beyond 90).")


def _expert_text(meta: dict) -> str:
    e = meta["expert"]
    planning = {
        "door": "D4RL's dense door reward with the palm-to-handle sign fixed "
                "(gymnasium-robotics 1.4.2 has +0.1 |palm - handle|; "
                "D4RL and gymnasium-robotics >= 1.4.3 use -0.1)",
        "hammer": "D4RL's dense hammer reward (palm sign fixed) plus shaping "
                  "-1.0 |palm - hammer| + 2 min(hammer_z, 0.08) "
                  "- 3 |head - nail| - 40 |nail - goal|",
        "pen": _pen_cost_text(e.get("cost", {})) + ("" if meta.get("consecutive") else
                                                    "; an episode is abandoned as soon as the pen is dropped"),
    }[meta["task"]]
    if meta.get("consecutive"):
        seeds = ("Seeds " + str(meta["seeds"]).split(" ")[0] + " were recorded consecutively and every episode is "
                 "kept, successful or not (no selection of the seeds the expert happens to solve); "
                 + (f"seeds {meta['unsuccessful_seeds']} never succeed" if meta.get("unsuccessful_seeds")
                    else "every one succeeds (success at any step, MoDem's sticky episode success)")
                 + ". Every episode runs the env's full episode length so it matches online episodes.")
        if meta.get("expert_tries", 1) > 1:
            tries = ", ".join(f"seed {ep.get('seed')}: {ep.get('expert_try', 1)}" for ep in meta["episodes"])
            seeds += (f" A seed whose episode failed was run again on the same target with another planner RNG "
                      f"seed, up to {meta['expert_tries']} tries (the first success is kept, else the last try); "
                      f"tries used: {tries}.")
    else:
        seeds = ("Seeds are tried in order; only successful episodes are kept (success at any step, MoDem's sticky "
                 "episode success), and every kept episode runs the env's full episode length so it matches online "
                 "episodes.")
        if meta.get("expert_tries", 1) > 1:
            tries = ", ".join(f"seed {ep.get('seed')}: {ep.get('expert_try', 1)}" for ep in meta["episodes"])
            seeds += (f" A seed whose episode failed was run again on the same target with another planner RNG "
                      f"seed (seed + 100000 k), up to {meta['expert_tries']} tries; the first success is kept and "
                      f"a seed is skipped only when every try failed. Tries used by the kept seeds: {tries}.")
    return (
        "The demonstrations come from a sampling-based MPC expert (MPPI) that plans on the true MuJoCo simulator "
        "with privileged state (the learner never sees it). Each agent step it saves the full MuJoCo state, rolls "
        f"{e['num_samples']} candidate action sequences of {e['horizon']} agent steps (action repeat 2, so "
        f"{2 * e['horizon'] * 0.01:.2f} s) out on a planning copy of the episode's model (made after reset; "
        f"noslip_iterations {e['noslip_iterations']} there), perturbs the mean with Gaussian noise (std "
        f"{e['noise_std']}) at {e['num_knots']} knots linearly interpolated over the horizon (the unperturbed mean "
        f"is one candidate), weights candidates by exp({e['temperature']} (R - Rmax) / (Rmax - Rmin)), "
        f"{e['num_iterations']} iteration(s), executes the first action through the env's action repeat 2 and "
        f"shifts the mean. Planning reward: {planning}.\n\n" + seeds + _execution_noise_text(meta)
    )


def _execution_noise_text(meta: dict) -> str:
    if not meta.get("execution_noise"):
        return ""
    return (f" The env executed each expert action plus Gaussian noise of std {meta['execution_noise']} (clipped to "
            "[-1, 1]; DART), and the executed action is what is stored: the expert recovers from its own "
            "perturbations, so the episodes show recoveries, and every stored transition is what the simulator did.")


def _merge_stats(eps: list[dict], stats: list[dict] | None) -> list[dict]:
    """Episodes of the metadata with the first success and action smoothness measured from the data."""
    if stats is None:
        return eps
    if len(stats) != len(eps):
        raise ValueError(f"The data holds {len(stats)} episodes, the metadata {len(eps)}.")
    for i, (e, s) in enumerate(zip(eps, stats)):
        if e.get("first_success", s["first_success"]) != s["first_success"]:
            raise ValueError(f"Episode {i}: the metadata says first success at step {e['first_success']}, the "
                             f"data at step {s['first_success']}.")
    return [{**e, **s} for e, s in zip(eps, stats)]


MODEM_ATTRIBUTION = (
    "**Source and license.** These are MoDem's released Adroit demonstrations (Hansen, Lin, Kumar, Rajeswaran, "
    "Wang, Rajeswaran: \"MoDem: Accelerating Visual Model-Based Reinforcement Learning with Demonstrations\", ICLR "
    "2023; facebookresearch/modem, MIT license), five per task, derived from human teleoperation, as redistributed "
    "unchanged in the GitHub repository yangsizhe/MoVie (MIT license, Copyright (c) 2023 yangsizhe), folder "
    "`src/algorithms/modem/demonstrations/adroit-<task>/`. This converted dataset is shared under the same MIT "
    "license; keep this attribution with it.")


def _modem_text(meta: dict, eps: list[dict]) -> list[str]:
    """How a MoDem import was made, and how closely re-simulating each file reproduced the file's own record."""
    tol = meta.get("modem_checks", {})
    lines = [MODEM_ATTRIBUTION, "",
             "**How they were converted** (`lerobot-gcvrl-import-demos --format modem`). Each file is loaded without "
             "running any code from it (numeric numpy arrays only). MoDem recorded `infos[t]['env_state']` after the "
             "first of the two physics sub-steps of action t (mj_envs v0 saves the state before simulating, and "
             "MoDem's wrapper steps twice per agent step): each frame is that state restored with "
             "gymnasium-robotics' `set_env_state`, the second sub-step simulated with a_t, and re-rendered with "
             "lerobot_gcvrl's camera (MoDem's own PNG frames are not used; they match within ~5/255 mean absolute "
             "difference, mostly MoDem's shadows). Actions are the file's. `next.success` and `next.reward` "
             "(success - 1) are the file's own recorded `goal_achieved`, as MoDem trains on them; frame 0 is the "
             "env's reset pose with the episode's randomised object, with the file's joint angles where they "
             "differ (pen).",
             "",
             "**How closely the re-simulation (MuJoCo 3) reproduces each file's record** (mujoco-py then), the checks "
             "a file must pass to import: median over agent steps of the largest joint/object position error <= "
             f"{tol.get('median_position', '?')}; object state (door latch and hinge; hammer and nail position; pen "
             f"position and axis) at the first recorded success and at the end <= {tol.get('object_state', '?')}; "
             f"success flags differing at <= {tol.get('success_steps', '?')} agent steps, with the same episode "
             "success.",
             "",
             "| episode | file | position error median / max | object error at first success / end | "
             "steps whose success differs | first success recorded / re-simulated |",
             "|---|---|---|---|---|---|"]
    for i, e in enumerate(eps):
        c = e.get("modem_check") or {}
        if not c:
            lines.append(f"| {i} | {e.get('file', '-')} | unchecked | | | |")
            continue
        first = c["object_error_first_success"]
        lines.append(f"| {i} | {e.get('file', '-')} | {c['position_error_median']:.1e} / {c['position_error_max']:.1e}"
                     f" | {'-' if first is None else f'{first:.1e}'} / {c['object_error_end']:.1e} | "
                     f"{c['success_steps_differing']} | {e['first_success']} / {c['first_success_resimulated']} |")
    return lines


def _how_made_lines(meta: dict, eps: list[dict]) -> list[str]:
    task, source = meta["task"], meta.get("source", "mppi_expert")
    lines = []
    if source == "mppi_expert":
        lines.append(_expert_text(meta))
    elif source == "modem":
        lines += _modem_text(meta, eps)
    else:
        lines.append(
            f"Imported from {source} demonstration files ({meta.get('import_source', '')}); every frame was "
            "re-rendered from the stored simulator state with lerobot_gcvrl's camera. Rewards and success flags "
            "were recomputed from the restored states with the env's success test."
            + (" Minari's episodes run at action repeat 1: every "
               f"{round(100 / meta['fps'])}th state and the first action of each group were kept."
               if source == "minari" else "")
        )
    lines += [
        "",
        f"- env: `lerobot_gcvrl.envs.adroit.GoalImageAdroitEnv(task={task!r}, image_size={meta['image_size']}, "
        f"camera={meta['camera']!r}, success_threshold={meta['success_threshold']!r})`, episode length "
        f"{meta['episode_length']} agent steps; success as in MoDem's mj_envs v0 when success_threshold is 'modem' "
        "(door hinge >= 1.0 rad, nail within 0.02 m; pen within 0.075 m and axis dot > 0.95)",
    ]
    if "failed_seeds" in meta:
        lines.append(f"- failed (skipped) seeds: {meta['failed_seeds'] or 'none'}")
    if task == "pen" and source == "mppi_expert" and not meta.get("consecutive"):
        lines += ["", _pen_bias_text(meta)]
    if task == "pen" and source in ("mppi_expert", "modem"):
        coverage = _pen_coverage_text(meta, eps)
        if coverage:
            lines += ["", coverage]
    for note in meta.get("notes", []):
        lines += ["", note]
    return lines


def _episode_lines(task: str, eps: list[dict], smooth_col: bool) -> list[str]:
    lines = []
    start = all("initial_progress" in e for e in eps)
    lines += ["", "## Episodes", "",
              "| episode | seed | length | first success (agent step) | success steps | final success | wall time (s) |"
              + (" mean abs action change |" if smooth_col else "") + (" initial progress |" if start else ""),
              "|---|---|---|---|---|---|---|" + ("---|" if smooth_col else "") + ("---|" if start else "")]
    for i, e in enumerate(eps):
        lines.append(f"| {i} | {e.get('seed', '-')} | {e['length']} | {e['first_success']} | {e['success_steps']} | "
                     f"{e['final_success']} | {e.get('wall_time_s', '-')} |"
                     + (f" {e['action_smoothness']:.3f} |" if smooth_col else "")
                     + (" " + ", ".join(f"{k} {v}" for k, v in e["initial_progress"].items()) + " |" if start else ""))
    if smooth_col:
        lines += ["", "Mean abs action change: mean `|a_t - a_{t-1}|` over the episode's consecutive actions and all "
                  "action dimensions."]
    if start:
        wall = ("Wall time: one episode of the expert on a shared 2-core CPU (rendering included). "
                if any("wall_time_s" in e for e in eps) else "")
        lines += ["", wall + "Initial progress: the task measurement at reset (pen_orien: dot of the pen axis with "
                  "the target axis)."]
    if smooth_col:
        lines += _character_text(task, eps)
    return lines


def _feature_lines(meta: dict) -> list[str]:
    task = meta["task"]
    lines = []
    layout = meta["sim_state_layout"]
    offsets, n = [], 0
    for name, size in layout:
        offsets.append(f"`{name}` [{n}:{n + size}]")
        n += size
    lines += [
        "", "## Features", "",
        f"- `{IMAGE_KEY}`: camera image before the action (video, {meta['image_size']} px, uint8 RGB)",
        f"- `{GOAL_KEY}`: the episode's goal image, the same in every frame (video)",
        f"- `{STATE_KEY}`: proprioception (float32, MoDem's slice of the state)",
        "- `action`: float32 in [-1, 1]",
        "- `next.reward`: sparse reward success - 1 after the action; `next.success`: success after the action; "
        "`next.done`: last frame of the episode",
        f"- `{SIM_STATE_KEY}`: full simulator state the frame was rendered from (float64, {n} values). Deliberately "
        "not an `observation.*` key: LeRobot feeds every `observation.*` vector to policies as state, and this is "
        "privileged. Layout: " + ", ".join(offsets) + ". `physics` is MuJoCo's `mjSTATE_INTEGRATION` state "
        "(`mj_getState`); " + _SIM_STATE_TEXT[task] + " Restore with `GoalImageAdroitEnv.set_sim_state(vec)` to "
        "re-render a frame at any camera or size. Stored as float64 in the parquet files (read them "
        "with `lerobot_gcvrl.demos.episodes.read_sim_states(root)` for full precision); `LeRobotDataset` items "
        "return it as a float32 tensor.",
        "",
        "## Loading",
        "",
        "```python",
        "from lerobot.datasets.lerobot_dataset import LeRobotDataset",
        f"ds = LeRobotDataset(\"{meta.get('repo_id', 'lerobot_gcvrl/gcvrl_adroit_' + task)}\", "
        f"root=\"datasets/{meta.get('repo_id', 'lerobot_gcvrl/gcvrl_adroit_' + task).split('/')[-1]}\",",
        "                    delta_timestamps={\"action\": [i / 50 for i in range(5)]})",
        "```",
    ]
    return lines


def dataset_description(meta: dict, stats: list[dict] | None = None) -> str:
    """The card's description. `stats` (read_demo_stats of the dataset) adds first success and action smoothness
    measured from the data; its first-success steps must agree with the metadata's."""
    task = meta["task"]
    eps = _merge_stats(meta["episodes"], stats)
    smooth_col = all(e.get("action_smoothness") is not None for e in eps)
    lines = [
        f"Goal-conditioned Adroit **{task}** demonstrations for lerobot_gcvrl ({len(eps)} episodes, "
        f"{sum(e['length'] for e in eps)} frames at {meta['fps']} fps = control rate).",
        "",
        f"Task string: \"{meta['task_description']}\"",
        "",
        "## How the demos were made",
        "",
    ]
    lines += _how_made_lines(meta, eps)
    lines += _episode_lines(task, eps, smooth_col)
    lines += _feature_lines(meta)
    return "\n".join(lines)


def dataset_card(repo_id: str, meta: dict, info: dict | None = None, stats: list[dict] | None = None) -> str:
    """The full README.md: hub card metadata + LeRobot's card template with our description."""
    from lerobot.datasets.utils import create_lerobot_dataset_card  # lazy: lerobot.datasets takes ~0.7 s to import

    description = dataset_description({**meta, "repo_id": repo_id}, stats)
    card = create_lerobot_dataset_card(tags=TAGS[1:], dataset_info=None, license=meta.get("license", "apache-2.0"),
                                       repo_id=repo_id,
                                       dataset_description=description)
    text = str(card)
    if info is not None:
        info = info if isinstance(info, dict) else info.to_dict()
        structure = f"[meta/info.json](meta/info.json):\n```json\n{json.dumps(info, indent=4)}\n```\n"
        text = text.replace("## Dataset Structure\n\n[More Information Needed]", f"## Dataset Structure\n\n{structure}")
    return text


def refresh_card(root) -> None:
    """Rewrite a dataset's README.md from its meta/gcvrl_demos.json, meta/info.json and the per-episode first
    success and action smoothness measured from its parquet files (nothing else is touched, no re-encoding)."""
    root = Path(root)
    meta = json.loads((root / META_FILE).read_text())
    info = json.loads((root / "meta" / "info.json").read_text())
    repo_id = meta.get("repo_id") or f"lerobot_gcvrl/{root.name}"
    (root / "README.md").write_text(dataset_card(repo_id, meta, info, read_demo_stats(root)))


def main(argv: list[str] | None = None) -> None:
    """`python -m lerobot_gcvrl.demos.card datasets/gcvrl_adroit_*`: rewrite the cards of recorded datasets after
    card.py changed (no re-recording, no re-encoding)."""
    p = argparse.ArgumentParser(description=main.__doc__)
    p.add_argument("roots", nargs="+", type=Path, help="LeRobotDataset root folders made by lerobot-gcvrl-record-demos")
    for root in p.parse_args(argv).roots:
        refresh_card(root)
        print(f"rewrote {root / 'README.md'}")


if __name__ == "__main__":
    main()

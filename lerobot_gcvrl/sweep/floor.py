"""The success a policy that does nothing gets on a task's eval seeds: the floor a Fig. 3 curve has to rise above.

Pen draws its target orientation at reset (euler x, y in U[-1, 1]). On some seeds the target lies close enough to the
pen's resting pose that holding the zero action passes MoDem's sticky success test within the first ~10 steps, so a
pen eval of 10 episodes can read 10 % for a policy that has learnt nothing. Door and hammer need the object moved.

    results/fig3/floor.json   {task: {"policy": "zero action", "seed": s, "successes": [0/1 per seed s + i], ...}}

The curves are evaluated on seeds eval_seed + i, i < eval_episodes (the training loop's held-out seeds), so the first
eval_episodes entries are the floor of those very episodes; the rest give the rate over more seeds.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig
from lerobot_gcvrl.envs.rollout import Keep, rollout
from lerobot_gcvrl.sweep.grid import CONFIG_DIR, Cell, read_config

FLOOR_FILE = "floor.json"
# Env settings are the same across a task's five configurations (configs/make_configs.py); any one of them will do.
REFERENCE_CONFIG = "d_balanced"


def eval_settings(task: str, scale: str = "cpu",
                  config_dir: Path = CONFIG_DIR) -> tuple[GCVRLAdroitEnvConfig, int, int]:
    """(env config, first eval seed, eval episodes) of the task's Fig. 3 runs."""
    cfg = read_config(Cell(task, REFERENCE_CONFIG, 1), scale, config_dir)
    env = GCVRLAdroitEnvConfig(**{k: v for k, v in cfg["env"].items() if k != "type"})
    online = cfg.get("online", {})
    return env, int(online.get("eval_seed", 100_000)), int(online.get("eval_episodes", 10))


def zero_action_successes(env_cfg: GCVRLAdroitEnvConfig, seed: int, episodes: int) -> list[bool]:
    """Episode success (sticky, as every eval counts it) of the all-zeros action on seeds seed ..
    seed + episodes - 1."""
    env = gym.make(env_cfg.gym_id, disable_env_checker=True, **env_cfg.gym_kwargs)
    zero = np.zeros(env.action_space.shape, np.float32)
    keep = Keep(frames=False, states=False)
    try:
        return [rollout(env, lambda _obs: zero, seed=seed + i, keep=keep).success
                for i in tqdm(range(episodes), desc=f"{env_cfg.task} zero action", unit="ep", leave=False)]
    finally:
        env.close()


def measure_floor(tasks, episodes: int | None = None, scale: str = "cpu", config_dir: Path = CONFIG_DIR,
                  eval_episodes: int | None = None) -> dict:
    """{task: floor record} for each task; `episodes` defaults to the runs' eval_episodes (their very seeds).
    `eval_episodes`: the runs' episodes per eval where a grid overrides its configs' (the door-50K grid's 20)."""
    if eval_episodes is not None and eval_episodes < 1:
        raise ValueError(f"eval_episodes must be >= 1, got {eval_episodes}.")
    out = {}
    for task in tasks:
        env_cfg, seed, configured = eval_settings(task, scale, config_dir)
        per_eval = configured if eval_episodes is None else eval_episodes
        n = per_eval if episodes is None else episodes
        if n < 1:  # 0 must not quietly mean "the default"
            raise ValueError(f"episodes must be >= 1, got {n}.")
        hits = zero_action_successes(env_cfg, seed, n)
        out[task] = {"policy": "zero action", "seed": seed, "eval_episodes": per_eval,
                     "successes": [int(h) for h in hits],
                     "measured": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    return out


def write_floor(out_dir: Path, floors: dict) -> Path:
    """Merge `floors` into out_dir/floor.json (other tasks' records stay), written atomically."""
    path = Path(out_dir) / FLOOR_FILE
    merged = {**load_floor(out_dir), **floors}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(merged, indent=2) + "\n")
    tmp.replace(path)
    return path


def load_floor(out_dir: Path) -> dict:
    path = Path(out_dir) / FLOOR_FILE
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e}); rerun `lerobot-gcvrl-sweep floor` to rewrite it.") from e


def floor_on_eval_seeds(record: dict) -> float:
    """% of the runs' own eval episodes (the first eval_episodes seeds) that the zero action solves."""
    hits = record["successes"][: record.get("eval_episodes", len(record["successes"]))]
    return 100.0 * sum(hits) / len(hits)


def floor_overall(record: dict) -> float:
    """% over every seed measured."""
    return 100.0 * sum(record["successes"]) / len(record["successes"])

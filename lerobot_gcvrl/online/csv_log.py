"""The run's CSV logs: train_log.csv (one row per collected episode) and eval_log.csv (one row per evaluation), and
the CSV reading/writing the plots and the sweep's gathering share (read_csv, write_csv).

Rows are appended as the run goes; at resume the logs are first brought in line with the checkpoint (migrate_logs).
"""

from __future__ import annotations

import csv
import logging
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: the sweep's gathering and the plots read CSVs without the env stack
    from lerobot_gcvrl.envs.rollout import Episode
    from lerobot_gcvrl.online.loop_state import LoopState
    from lerobot_gcvrl.online.rewards import LabelledRewards

log = logging.getLogger(__name__)
TRAIN_LOG, EVAL_LOG = "train_log.csv", "eval_log.csv"
EVAL_FIELDS = ["step", "wall_s", "phase", "success_rate", "avg_return", "avg_dense_return", "n_episodes"]
TRAIN_FIELDS = ["step", "episode", "wall_s", "phase", "return", "vip_return", "success", "demo_share", "updates",
                *(f"loss_{k}" for k in ("total", "consistency", "reward", "value", "model", "pi", "q_mean", "bc")),
                *(f"s_{k}" for k in ("env", "act", "vip", "update", "bc", "eval"))]


def read_csv(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def write_csv(path: Path, rows: list[dict], fields: list[str]) -> Path:
    """Rows under `fields` (extra keys ignored), written to a temp file and renamed into place."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)
    return path


def episode_fields(ep: Episode, labelled: LabelledRewards, seeding: bool) -> dict:
    """What the train_log row takes from the episode itself (JSON-able: a checkpoint inside its update block keeps
    it in LoopState.pending_episode)."""
    return {"phase": "seed" if seeding else "tdmpc", "return": float(ep.sparse_rewards.sum()),
            "vip_return": float(labelled.vip.sum()), "success": bool(ep.success)}


def train_row(state: LoopState, wall_s: float, episode: dict, demo_share: float, losses: dict,
              seconds: dict) -> dict:
    """The train_log row of the episode just collected and its updates (`episode`: episode_fields; `seconds`: the
    time split so far)."""
    return {"step": state.step, "episode": state.episodes, "wall_s": round(wall_s, 1), **episode,
            "demo_share": demo_share, "updates": state.updates, **{f"loss_{k}": v for k, v in losses.items()},
            **{f"s_{k}": round(v, 2) for k, v in seconds.items()}}


def eval_row(step: int, wall_s: float, tag: str, result: dict, n_episodes: int) -> dict:
    """The eval_log row of one evaluation (`result`: what online.rollout.evaluate returns)."""
    return {"step": step, "wall_s": round(wall_s, 1), "phase": tag.split("_")[0],
            "success_rate": result["success_rate"], "avg_return": result["avg_return"],
            "avg_dense_return": round(result["avg_dense_return"], 2), "n_episodes": n_episodes}


def append_csv(path: Path, row: dict, fields: list[str]) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        if new:
            writer.writeheader()
        writer.writerow(row)


def migrate_csv(path: Path, fields: list[str], max_step: int | None = None) -> None:
    """On resume: rewrite a log written by an older version (other columns) under the current header, so the rows
    appended next line up with it, and drop the rows beyond the checkpoint's step `max_step` (written after the
    checkpoint by a run killed before its next one; the resumed run writes them again)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        same_header = reader.fieldnames == fields
    old_rows = rows if max_step is None else [r for r in rows if not r.get("step") or float(r["step"]) <= max_step]
    if same_header and len(old_rows) == len(rows):
        return
    if len(old_rows) < len(rows):
        log.warning("%s: dropping %d rows beyond the checkpoint's step %d", path, len(rows) - len(old_rows), max_step)
    write_csv(path, old_rows, fields)


def migrate_logs(out: Path, max_step: int) -> None:
    """Both logs of the run in `out`, brought in line with the checkpoint at agent step `max_step`."""
    migrate_csv(out / EVAL_LOG, EVAL_FIELDS, max_step=max_step)
    migrate_csv(out / TRAIN_LOG, TRAIN_FIELDS, max_step=max_step)

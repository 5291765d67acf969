"""Record MPPI-expert demonstrations of one task as a LeRobotDataset (resumable per episode).

    lerobot-gcvrl-record-demos --task door --num-episodes 5 [--root datasets/gcvrl_adroit_door] [--start-seed 0]
    lerobot-gcvrl-record-demos --task pen --num-episodes 5 --start-seed 0 --consecutive   # seeds 0-4, all kept
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from lerobot_gcvrl.demos.record import RecordConfig, record_demos
from lerobot_gcvrl.task_table import TASK_TABLE


def parse_args(argv: list[str] | None = None) -> RecordConfig:
    d = RecordConfig()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=list(TASK_TABLE), default=d.task)
    p.add_argument("--num-episodes", type=int, default=d.num_episodes, help="successful episodes to keep")
    p.add_argument("--root", type=Path, default=None, help="dataset folder (default datasets/gcvrl_adroit_<task>)")
    p.add_argument("--repo-id", default=None, help="dataset repo id (default lerobot_gcvrl/gcvrl_adroit_<task>)")
    p.add_argument("--staging-dir", type=Path, default=None,
                   help="per-episode staging for resuming (default ~/.cache/lerobot_gcvrl/staging/<root name>)")
    p.add_argument("--start-seed", type=int, default=d.start_seed)
    p.add_argument("--max-attempts", type=int, default=d.max_attempts, help="seeds tried at most")
    p.add_argument("--image-size", type=int, default=d.image_size)
    p.add_argument("--camera", default=d.camera)
    p.add_argument("--success-threshold", choices=["modem", "gymnasium"], default=d.success_threshold)
    p.add_argument("--episode-length", type=int, default=None, help="agent steps (default: the task's MoDem length)")
    p.add_argument("--vcodec", default=d.vcodec, help="video codec (libsvtav1, h264, ...)")
    p.add_argument("--expert", type=json.loads, default={},
                   help='MPPI overrides as JSON, e.g. \'{"num_samples": 128, "horizon": 15}\'')
    p.add_argument("--keep-failures", action="store_true", help="keep unsuccessful episodes too (debugging)")
    p.add_argument("--consecutive", action="store_true",
                   help="record exactly --num-episodes consecutive seeds from --start-seed and keep every one, "
                        "successful or not (full length, no abort on a dropped pen)")
    p.add_argument("--expert-tries", type=int, default=d.expert_tries,
                   help="re-run a failed seed (same target) with another planner RNG seed, up to this many tries; "
                        "the first success is kept, else (--consecutive) the last try")
    p.add_argument("--seeds", type=int, nargs="+", default=None,
                   help="record exactly these seeds, each required to succeed (a selection rule stated in a --note), "
                        "instead of the first --num-episodes successes from --start-seed")
    p.add_argument("--execution-noise", type=float, default=d.execution_noise,
                   help="std of Gaussian noise on each executed expert action (DART: demos with recoveries); "
                        "the executed action is recorded")
    p.add_argument("--note", action="append", default=[], help="a paragraph for the dataset card (repeatable)")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    return RecordConfig(task=a.task, num_episodes=a.num_episodes, root=a.root, repo_id=a.repo_id,
                        staging_dir=a.staging_dir, start_seed=a.start_seed, max_attempts=a.max_attempts,
                        image_size=a.image_size, camera=a.camera, success_threshold=a.success_threshold,
                        episode_length=a.episode_length, vcodec=a.vcodec, expert=a.expert,
                        require_success=not a.keep_failures, consecutive=a.consecutive, expert_tries=a.expert_tries,
                        seeds=a.seeds, execution_noise=a.execution_noise, notes=a.note, progress=not a.no_progress)


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    root = record_demos(parse_args(argv))
    print(f"Dataset written to {root}")


if __name__ == "__main__":
    main()

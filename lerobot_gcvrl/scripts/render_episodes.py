"""Render one goal-image episode per task with a random policy: an mp4 (policy view | goal) and the goal PNG.

    python -m lerobot_gcvrl.scripts.render_episodes --output-dir outputs/demo [--tasks door hammer pen]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tqdm import tqdm

import lerobot_gcvrl  # noqa: F401  (headless GL backend before mujoco)
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.envs.rollout import Keep, rollout
from lerobot_gcvrl.task_table import TASK_TABLE
from lerobot_gcvrl.video import write_mp4, write_png


def render_random_episode(task: str, out_dir: Path, seed: int, image_size: int, camera: str) -> dict:
    env = GoalImageAdroitEnv(task=task, image_size=image_size, camera=camera)
    env.action_space.seed(seed)  # its own RNG: env.reset(seed) does not touch it
    with tqdm(total=env.episode_length, desc=f"{task} (random policy)", leave=False) as bar:
        ep = rollout(env, lambda obs: env.action_space.sample(), seed,
                     keep=Keep(frames=False, states=False, video=True), on_step=bar.update)
    video = write_mp4(out_dir / f"{task}_random_episode.mp4", ep.video, fps=env.metadata["render_fps"])
    png = write_png(out_dir / f"{task}_goal.png", ep.goal)
    env.close()
    return {"task": task, "seed": seed, "steps": len(ep), "return": float(ep.sparse_rewards.sum()),
            "success": ep.success, "video": str(video), "goal_png": str(png)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--output-dir", type=Path, default=Path("outputs/demo"))
    parser.add_argument("--tasks", nargs="+", default=list(TASK_TABLE), choices=list(TASK_TABLE))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--camera", default="view_1")
    args = parser.parse_args(argv)
    results = [render_random_episode(t, args.output_dir, args.seed, args.image_size, args.camera) for t in args.tasks]
    (args.output_dir / "summary.json").write_text(json.dumps(results, indent=2))
    for r in results:
        print(f"{r['task']:>6}: {r['steps']} steps, return {r['return']:.0f}, success {r['success']} -> {r['video']}")


if __name__ == "__main__":
    main()

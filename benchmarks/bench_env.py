"""Env throughput: agent steps/s (action repeat 2) per task, physics only and with rendering at 84 and 224 px.

Peer in the same run: gymnasium-robotics' own rgb_array rendering (MujocoRenderer at default visual settings:
shadows, reflections, multisampling on) at the same camera and size, which is what a plain gym.make gives.

    python benchmarks/bench_env.py [--steps 200]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import lerobot_gcvrl  # noqa: F401,E402
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv  # noqa: E402


def rate(fn, steps: int) -> float:
    fn()  # warm-up (GL context, caches)
    t = time.perf_counter()
    for _ in range(steps):
        fn()
    return steps / (time.perf_counter() - t)


def bench_task(task: str, steps: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    row = {}
    for size in (84, 224):
        env = GoalImageAdroitEnv(task=task, image_size=size)
        env.reset(seed=0)
        actions = rng.uniform(-1, 1, (steps + 1, env.action_space.shape[0])).astype(np.float32)
        it = iter(actions)

        def full_step():
            if env._t >= env.episode_length:
                env.reset()
            env.step(next(it))

        if size == 84:
            it_phys = iter(actions)

            def physics_only():
                a = next(it_phys)
                for _ in range(env.action_repeat):
                    env.sim.step(a)

            row["physics"] = rate(physics_only, steps)
            env.reset(seed=0)
        row[f"ours {size}px"] = rate(full_step, steps)

        # Peer: gymnasium's MujocoRenderer (default visual settings), same camera and size, 2 physics steps + 1 frame.
        peer = env.spec_task.sim_class(reward_type="dense", render_mode="rgb_array", width=size, height=size,
                                       camera_name="fixed")
        peer.reset(seed=0)
        it_peer = iter(actions)

        def peer_step():
            a = next(it_peer)
            for _ in range(env.action_repeat):
                peer.step(a)
            peer.render()

        row[f"gym {size}px"] = rate(peer_step, max(20, steps // 10))
        peer.close()
        env.close()
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    print(f"# {time.strftime('%Y-%m-%d')}  {platform.processor() or platform.machine()}  {os.cpu_count()} cores  "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}  OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}")
    cols = ["physics", "ours 84px", "gym 84px", "ours 224px", "gym 224px"]
    print("agent steps/s (1 agent step = 2 simulator steps; 'ours' includes the goal-image obs and proprioception)")
    print(f"| task | {' | '.join(cols)} |")
    print("|" + "---|" * (len(cols) + 1))
    for task in ("door", "hammer", "pen"):
        row = bench_task(task, args.steps)
        print(f"| {task} | " + " | ".join(f"{row[c]:.0f}" for c in cols) + " |")


if __name__ == "__main__":
    main()

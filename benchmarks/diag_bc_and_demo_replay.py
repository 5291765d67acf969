"""Diagnostic: can phase 1 (BC on the 5 demos) reproduce the demos, and how fragile are the demos themselves?

Prints two tables for one task:
1. Open-loop replay of each demo's actions from its own env seed: exact, with Gaussian action noise, smoothed over
   3 / 5 steps, with a constant +-0.05 bias per action dimension. Success per demo.
2. The BC prior pi(h(o)) after phase 1 (the real loop's bc_pretrain on the task's b_bc CPU config), acting without
   noise on the demo seeds themselves (its training distribution): success, and the palm's distance to the handle
   (door) at agent steps 0, 10, 20, 40, 80 against the demo's.

    python benchmarks/diag_bc_and_demo_replay.py --task door [--bc-steps 1000]

Not a speed benchmark: a measurement of why the learner starts from nothing at the CPU scale (results/online/
learner_diagnostics.md).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from lerobot_gcvrl.task_table import TASK_TABLE


def replay_table(task: str, env, demos, seeds: list[int]) -> None:
    from lerobot_gcvrl.envs.rollout import Keep, rollout

    keep = Keep(frames=False, states=False)

    def success(actions: np.ndarray, seed: int) -> bool:
        it = iter(actions.astype(np.float32))
        return rollout(env, lambda o: next(it), seed=seed, keep=keep).success

    rng = np.random.default_rng(0)
    smooth = lambda a, k: np.stack([a[max(0, t - k // 2):t + k // 2 + 1].mean(0) for t in range(len(a))])  # noqa: E731
    variants = {
        "exact": lambda a: a,
        "noise std 0.05": lambda a: np.clip(a + rng.normal(0, 0.05, a.shape), -1, 1),
        "noise std 0.09": lambda a: np.clip(a + rng.normal(0, 0.09, a.shape), -1, 1),
        "smoothed, 3 steps": lambda a: smooth(a, 3),
        "smoothed, 5 steps": lambda a: smooth(a, 5),
        "bias +-0.05": lambda a: np.clip(a + 0.05 * rng.choice([-1, 1], a.shape[1]), -1, 1),
    }
    jitter = np.mean([np.abs(np.diff(d.actions, axis=0)).mean() for d in demos])
    print(f"\n{task}: open-loop replay of the demo actions from the demo seeds {seeds} "
          f"(mean |a_t - a_t-1| {jitter:.3f})")
    print(f"| actions | {' | '.join(f'seed {s}' for s in seeds)} | solved |")
    print("|---|" + "---|" * (len(seeds) + 1))
    for name, f in variants.items():
        ok = [success(f(d.actions.astype(np.float64)), s) for d, s in zip(demos, seeds)]
        print(f"| {name} | {' | '.join('yes' if o else 'no' for o in ok)} | {sum(ok)}/{len(ok)} |")


def bc_table(task: str, bc_steps: int, seeds: list[int], root: Path, repo_id: str, heldout: int = 10) -> None:
    import draccus

    from lerobot_gcvrl.envs.tasks import _site
    from lerobot_gcvrl.online import loop
    from lerobot_gcvrl.online.configuration import GCVRLTrainConfig
    from lerobot_gcvrl.online.rollout import PolicyActor
    from lerobot_gcvrl.online.run import check_inputs, make_run

    out = Path(tempfile.mkdtemp(prefix=f"diag_bc_{task}_")) / "run"
    cfg = draccus.parse(GCVRLTrainConfig, config_path=f"configs/{task}/b_bc_cpu.json",
                        args=[f"--output_dir={out}", f"--online.bc_steps={bc_steps}", "--online.eval_episodes=1",
                              f"--dataset.root={root}", f"--dataset.repo_id={repo_id}",
                              "--online.eval_videos=0"])
    run = make_run(cfg, check_inputs(cfg))
    loop.bc_pretrain(run)
    env = run.env.unwrapped
    actor = PolicyActor(run.policy, run.pre, run.post, use_prior=True, std=0.0)
    run.policy.eval()
    print(f"\n{task}: BC prior after {bc_steps} phase-1 updates (batch {cfg.batch_size}; last BC loss "
          f"{run.last_losses['bc']:.4f}), on the demo seeds")
    door = task == "door"

    def trace(act, seed):
        actor.reset()
        obs, _ = env.reset(seed=seed)
        dist, solved = [], False
        for t in range(env.episode_length):
            obs, _, _, _, info = env.step(act(obs, t))
            solved = solved or info["is_success"]
            if door:
                dist.append(float(np.linalg.norm(_site(env.sim, "S_grasp") - _site(env.sim, "S_handle"))))
        return solved, np.array(dist)

    held = [cfg.online.eval_seed + i for i in range(heldout)]
    solved = []
    for seed in held:
        solved.append(trace(lambda o, t: actor(o), seed)[0])
    if held:
        print(f"heldout: the prior solves {sum(solved)}/{len(held)} of the eval seeds {held[0]}..{held[-1]}")
    steps = [0, 10, 20, 40, 80]
    print("| seed | prior solved | demo solved |" + (" palm-handle (m) at t=" + ",".join(map(str, steps)) +
                                                     ": prior / demo |" if door else ""))
    print("|---|---|---|" + ("---|" if door else ""))
    for i, seed in enumerate(seeds):
        demo = run.demos[i]
        ok_p, d_p = trace(lambda o, t: actor(o), seed)
        ok_d, d_d = trace(lambda o, t: demo.actions[t], seed)
        row = f"| {seed} | {'yes' if ok_p else 'no'} | {'yes' if ok_d else 'no'} |"
        if door:
            row += f" {', '.join(f'{d_p[t]:.2f}' for t in steps)} / {', '.join(f'{d_d[t]:.2f}' for t in steps)} |"
        print(row)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=list(TASK_TABLE), default="door")
    p.add_argument("--bc-steps", type=int, default=1000)
    p.add_argument("--skip-bc", action="store_true", help="only the replay table")
    p.add_argument("--heldout", type=int, default=10, help="also run the prior on this many held-out eval seeds")
    p.add_argument("--dataset", type=Path, default=None, help="demo dataset (default datasets/gcvrl_adroit_<task>)")
    p.add_argument("--repo-id", default=None, help="its repo id (default lerobot_gcvrl/gcvrl_adroit_<task>)")
    args = p.parse_args()
    import lerobot_gcvrl  # noqa: F401  (MUJOCO_GL before mujoco)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
    from lerobot_gcvrl.demos.loading import load_demo_episodes

    root = args.dataset or Path(f"datasets/gcvrl_adroit_{args.task}")
    repo_id = args.repo_id or f"lerobot_gcvrl/gcvrl_adroit_{args.task}"
    seeds = [e["seed"] for e in json.loads((root / "meta" / "gcvrl_demos.json").read_text())["episodes"]]
    env = GoalImageAdroitEnv(task=args.task, image_size=64)
    demos = load_demo_episodes(LeRobotDataset(repo_id, root=root), env)
    replay_table(args.task, env, demos, seeds)
    env.close()
    if not args.skip_bc:
        bc_table(args.task, args.bc_steps, seeds, root, repo_id, args.heldout)


if __name__ == "__main__":
    main()

"""Benchmark: the whole online loop of configuration (d) at the CPU config, this checkout vs a peer checkout.

For each checkout (this one, and --peer, e.g. a git worktree of an older commit), in separate processes alternated
in one run:
  loop     `lerobot-gcvrl-train --config_path configs/<task>/d_balanced_cpu.json` for --steps agent steps (BC
           shortened to --bc-steps, a random-init VIP encoder so no weights are needed); agent steps/s is measured
           over the warm part (from the first episode after the seeding updates to the end, the config's own eval
           schedule included), with the time split of that part;
  kernels  one update (B=64, H=3, 64 px, bf16) and one MPPI action (128 x 4, H=3) at the CPU config, with their
           fraction of the FLOP floor (FLOPs counted on the fp32 twin as bench_tdmpc.py does, divided by the bf16
           matmul rate measured in the same process).

    git worktree add /tmp/peer 9d13b7e
    .venv/bin/python benchmarks/bench_loop.py --peer /tmp/peer --steps 1200
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------------------------- kernels (in-process)
def _update_step(policy, batch):
    """One update as the loop does it, with the checkout's own optimizer preset (fused Adam where it has one)."""
    import torch

    try:
        from lerobot_gcvrl.policies.gcvrl_tdmpc.optim import FusedAdamConfig

        opt = FusedAdamConfig(lr=3e-4).build(policy.get_optim_params())
    except ImportError:  # an older checkout: LeRobot's plain Adam
        opt = torch.optim.Adam(policy.get_optim_params(), lr=3e-4)
    params = list(policy.get_optim_params())
    policy.train()

    def step():
        loss, _ = policy.forward(dict(batch))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 10.0)
        opt.step()
        policy.update()

    return step


def _loop_batch(bt):
    """The batch as the checkout's replay buffer hands it over: uint8 windows with one goal per sample where the
    checkout stores them so (it has the pixel kernel), float32 in [0, 1] with the goal per frame before."""
    import torch

    batch = bt.ours_batch()
    try:
        from lerobot_gcvrl.policies.gcvrl_tdmpc import pixel_kernel  # noqa: F401
    except ImportError:
        return batch
    for k in ("observation.images.image", "observation.images.goal"):
        batch[k] = (batch[k] * 255).round().to(torch.uint8)
    batch["observation.images.goal"] = batch["observation.images.goal"][:, 0].contiguous()
    return batch


def kernels(iters: int) -> dict:
    import torch

    sys.path.insert(0, str(Path(__file__).parent))
    import bench_tdmpc as bt

    bt.IMG, bt.B, bt.H = 64, 64, 3
    torch.set_num_threads(1)
    torch.manual_seed(0)
    import lerobot_gcvrl  # noqa: F401

    cpu = dict(horizon=3, num_samples=128, num_elites=16, num_pi_trajs=8, iterations=4)
    rate16 = bt.matmul_rate(torch.bfloat16)
    out = {"matmul_bf16_gflops": rate16 / 1e9}
    pol = bt.ours_policy(bf16_autocast=True, **cpu)
    twin = bt.ours_policy(bf16_autocast=False, **cpu)
    step = _update_step(pol, _loop_batch(bt))
    flops = bt.count_flops(bt.update_fn(twin, bt.ours_batch, list(twin.get_optim_params()))[1])
    sec = bt.timed(step, iters, warmup=3)
    out.update(update_s=sec, update_gflop=flops / 1e9, update_floor=flops / rate16 / sec)
    act = bt.act_fn(pol, bt.ours_obs)
    flops = bt.count_flops(bt.act_fn(twin, bt.ours_obs))
    sec = bt.timed(act, max(iters, 10), warmup=3)
    out.update(mppi_s=sec, mppi_gflop=flops / 1e9, mppi_floor=flops / rate16 / sec)
    return out


# ---------------------------------------------------------------------------------------------- the loop (a run)
def run_loop(checkout: Path, task: str, steps: int, bc_steps: int, out_dir: Path) -> dict:
    cfg = checkout / "configs" / task / "d_balanced_cpu.json"
    cmd = [sys.executable, "-m", "lerobot_gcvrl.scripts.train", f"--config_path={cfg}", f"--output_dir={out_dir}",
           f"--online.agent_steps={steps}", f"--online.bc_steps={bc_steps}", f"--online.save_freq={10 * steps}",
           "--online.vip_path=random18@64", "--seed=1", "--online.eval_videos=0"]
    env = {**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "HF_HUB_OFFLINE": "1"}
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=checkout, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{checkout}: training failed:\n{r.stderr[-3000:]}")
    rows = list(csv.DictReader(open(out_dir / "train_log.csv")))
    seed_steps = json.loads((out_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json")
                            .read_text())["online"]["seed_steps"]
    warm = [r for r in rows if int(r["step"]) > seed_steps]
    first, last = warm[0], warm[-1]
    summary = json.loads((out_dir / "summary.json").read_text())
    span = float(last["wall_s"]) - float(first["wall_s"])
    # Evals and checkpoints happen after an episode's row is written: the final eval is after the last row.
    final_eval = summary["time_split_s"].get("eval", 0.0) - float(last.get("s_eval") or 0.0)
    parts = {k[2:]: float(last[k] or 0) - float(first[k] or 0) for k in last if k.startswith("s_")}
    return {"steps_per_s": (int(last["step"]) - int(first["step"])) / span, "warm_steps": int(last["step"]) -
            int(first["step"]), "split_s": parts, "final_eval_s": final_eval, "wall_s": time.perf_counter() - t0,
            "peak_rss_mib": summary.get("peak_rss_mib")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--peer", type=Path, default=None, help="another checkout to compare with (e.g. a worktree)")
    p.add_argument("--task", default="door")
    p.add_argument("--steps", type=int, default=1200, help="agent steps per loop run (>= seed_steps + 1 eval)")
    p.add_argument("--bc-steps", type=int, default=100)
    p.add_argument("--iters", type=int, default=15, help="kernel timing iterations (median)")
    p.add_argument("--skip-loop", action="store_true")
    p.add_argument("--kernels-json", action="store_true", help=argparse.SUPPRESS)  # child mode
    args = p.parse_args()
    if args.kernels_json:
        print(json.dumps(kernels(args.iters)))
        return
    checkouts = {"this checkout": HERE, **({f"peer {args.peer.name}": args.peer.resolve()} if args.peer else {})}
    results = {}
    for name, checkout in checkouts.items():
        env = {**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": "1"}
        r = subprocess.run([sys.executable, __file__, "--kernels-json", "--iters", str(args.iters)], env=env,
                           capture_output=True, text=True, cwd=checkout)
        if r.returncode != 0:
            raise SystemExit(f"{name}: kernel bench failed:\n{r.stderr[-3000:]}")
        results[name] = {"kernels": json.loads(r.stdout.strip().splitlines()[-1])}
        print(f"{name}: kernels {results[name]['kernels']}", flush=True)
    if not args.skip_loop:
        for name, checkout in checkouts.items():
            with tempfile.TemporaryDirectory() as tmp:
                results[name]["loop"] = run_loop(checkout, args.task, args.steps, args.bc_steps, Path(tmp) / "run")
            print(f"{name}: loop {results[name]['loop']}", flush=True)

    load = os.getloadavg()[0]
    print()
    print(f"{date.today()} | {platform.machine()} | 1 thread per process | load avg {load:.2f} | task {args.task}, "
          f"config d_balanced_cpu, {args.steps} agent steps (BC {args.bc_steps} steps, random-init VIP)")
    print()
    print("| checkout | loop agent steps/s (warm) | split of the warm part (s) | update ms (share of bf16 floor) "
          "| MPPI action ms (share) |")
    print("|---|---:|---|---:|---:|")
    for name, res in results.items():
        k = res["kernels"]
        loop = res.get("loop")
        split = "–" if loop is None else ", ".join(f"{a} {b:.0f}" for a, b in loop["split_s"].items() if b > 0.5)
        rate = "–" if loop is None else f"{loop['steps_per_s']:.2f}"
        print(f"| {name} | {rate} | {split} | {1e3 * k['update_s']:.0f} ({k['update_floor']:.0%}) | "
              f"{1e3 * k['mppi_s']:.1f} ({k['mppi_floor']:.0%}) |")
    if args.peer and not args.skip_loop:
        a, b = (results[n]["loop"]["steps_per_s"] for n in checkouts)
        print(f"\nloop speed-up vs peer: {a / b:.2f}x (target 3x)")
    print(f"bf16 matmul rate measured: {results['this checkout']['kernels']['matmul_bf16_gflops']:.0f} GFLOP/s")


if __name__ == "__main__":
    main()

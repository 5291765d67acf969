"""Seconds per BC step: `lerobot-train --policy.phase=bc` on the shipped demos, before/after the bc-phase windows and
with other loader options, next to the same BC step inside `lerobot-gcvrl-train`, all in one run, alternating.

    python benchmarks/bench_lerobot_train.py                     # defaults: door demos, B=64, 40 steps, 2 rounds
    python benchmarks/bench_lerobot_train.py --steps 60 --rounds 3 --variants before,after,after_w1

What is timed:
- lerobot-train (the real CLI, `lerobot.scripts.lerobot_train.main` in a fresh process): s/step = updt_s + data_s of
  its log lines (data_s is the wait for the next batch, so with workers it is what loading adds on top of the update),
  averaged over the log windows after the first (the first holds start-up and the first batches).
  "before" runs the same CLI with the config's delta indices patched back to the tdmpc windows for every phase (what
  lerobot-train asked for before the bc-phase windows: frame_stack + H frames per video, H actions and rewards).
- in-loop: the real `lerobot-gcvrl-train` with `--online.bc_steps=N` and a 1-episode online phase; s/step = its
  summary.json time split "bc" / N (phase 1 samples windows from the uint8 demo buffer in memory).
- items (optional, --items N): ms per dataset item for the tdmpc/bc windows and the torchcodec/pyav decoders, read
  straight from LeRobotDataset (what lerobot-train's loader pays per sample).

lerobot-train builds the policy from the dataset's features, so it trains at the dataset's image size (224 px for the
shipped demos); the in-loop rows are run at that size (the same BC step) and at --inloop-small-size (the CPU configs'
64 px, re-rendered demos) for reference. Use OMP_NUM_THREADS=1 on small machines; timings on a busy machine are
contended, which is why every variant runs in every round.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

# A CLI entry that runs lerobot-train in this process, optionally with the old (tdmpc-for-every-phase) windows.
TRAIN_ENTRY = r"""
import sys
if sys.argv[1] == "before":
    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig as C
    from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec
    C.window = property(lambda s: WindowSpec.for_phase(s.frame_stack, s.horizon, "tdmpc"))
sys.argv = ["lerobot-train", *sys.argv[2:]]
from lerobot.scripts.lerobot_train import main
main()
"""

# name -> (windows, num_workers, video backend)
TRAIN_VARIANTS = {
    "before": ("before", 0, "torchcodec"),
    "before_w1": ("before", 1, "torchcodec"),
    "after": ("after", 0, "torchcodec"),
    "after_w1": ("after", 1, "torchcodec"),
    "after_pyav": ("after", 0, "pyav"),
    "after_pyav_w1": ("after", 1, "pyav"),
}
INLOOP_VARIANTS = ("inloop", "inloop_small")
DEFAULT_VARIANTS = "before,after,after_w1,after_pyav,inloop,inloop_small"

LOG_RE = re.compile(r"step:(\S+) .*?updt_s:([0-9.]+) data_s:([0-9.]+)")


def _env() -> dict:
    return {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1"), "HF_HUB_OFFLINE": "1",
            "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _dataset_image_size(root: Path) -> int:
    info = json.loads((root / "meta" / "info.json").read_text())
    return int(info["features"]["observation.images.image"]["shape"][0])


def run_lerobot_train(name: str, args, workdir: Path) -> dict:
    windows, workers, backend = TRAIN_VARIANTS[name]
    out = workdir / f"lt_{name}_{time.monotonic_ns()}"
    cmd = [sys.executable, "-c", TRAIN_ENTRY, windows,
           "--policy.type=gcvrl_tdmpc", "--policy.phase=bc", "--policy.device=cpu", "--policy.push_to_hub=false",
           *args.policy_args,
           f"--dataset.repo_id={args.repo_id}", f"--dataset.root={args.dataset}",
           f"--dataset.video_backend={backend}",
           "--env.type=gcvrl_adroit", f"--env.task={args.task}", f"--env.image_size={args.image_size}",
           f"--batch_size={args.batch_size}", f"--steps={args.steps}", f"--num_workers={workers}",
           f"--log_freq={args.log_freq}", "--env_eval_freq=1000000000", "--save_checkpoint=false",
           f"--output_dir={out}"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    log = proc.stdout + proc.stderr
    shutil.rmtree(out, ignore_errors=True)
    if proc.returncode != 0:
        raise RuntimeError(f"lerobot-train {name} failed:\n{log[-3000:]}")
    windows_seen = [(float(u), float(d)) for _, u, d in LOG_RE.findall(log)]
    if len(windows_seen) < 2:
        raise RuntimeError(f"lerobot-train {name}: expected >= 2 log lines, got {len(windows_seen)}:\n{log[-2000:]}")
    used = windows_seen[1:]  # drop the first window (start-up)
    return {"s_per_step": statistics.mean(u + d for u, d in used), "updt_s": statistics.mean(u for u, _ in used),
            "data_s": statistics.mean(d for _, d in used), "wall_s": wall}


def run_inloop(name: str, args, workdir: Path) -> dict:
    size = args.image_size if name == "inloop" else args.inloop_small_size
    steps = args.inloop_steps if name == "inloop" else args.inloop_small_steps
    out = workdir / f"il_{name}_{time.monotonic_ns()}"
    cmd = [str(BIN / "lerobot-gcvrl-train"), f"--config_path={args.inloop_config}",
           f"--dataset.repo_id={args.repo_id}", f"--dataset.root={args.dataset}", f"--env.task={args.task}",
           f"--env.image_size={size}", f"--batch_size={args.batch_size}", *args.policy_args,
           f"--online.bc_steps={steps}", "--online.bc_pretrain=true", "--online.agent_steps=1",
           "--online.buffer_capacity=1000", "--online.eval_episodes=1", "--online.eval_videos=0",
           "--online.save_freq=1000000000", "--online.use_vip_reward=false", "--online.demo_schedule=none",
           f"--output_dir={out}"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    summary_file = out / "summary.json"
    if proc.returncode != 0 or not summary_file.exists():
        raise RuntimeError(f"lerobot-gcvrl-train {name} failed:\n{(proc.stdout + proc.stderr)[-3000:]}")
    bc_s = json.loads(summary_file.read_text())["time_split_s"]["bc"]
    shutil.rmtree(out, ignore_errors=True)
    return {"s_per_step": bc_s / steps, "updt_s": float("nan"), "data_s": float("nan"), "wall_s": wall}


def bench_items(args) -> list[tuple[str, float]]:
    """ms per LeRobotDataset item for the two windows x two decoders (one process, alternating, median of rounds)."""
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    import lerobot_gcvrl  # noqa: F401
    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig

    meta = LeRobotDatasetMetadata(args.repo_id, root=args.dataset)
    horizon = next((int(a.split("=", 1)[1]) for a in args.policy_args if a.startswith("--policy.horizon=")), 5)
    datasets = {}
    for phase in ("tdmpc", "bc"):
        delta = resolve_delta_timestamps(GCVRLTDMPCConfig(phase=phase, horizon=horizon, device="cpu"), meta)
        for backend in ("torchcodec", "pyav"):
            datasets[f"{phase} windows, {backend}"] = LeRobotDataset(
                args.repo_id, root=args.dataset, delta_timestamps=delta, video_backend=backend, return_uint8=True)
    rng = np.random.default_rng(0)
    times: dict[str, list[float]] = {k: [] for k in datasets}
    for _ in range(3):
        for k, ds in datasets.items():
            idx = rng.integers(0, len(ds), args.items)
            ds[int(idx[0])]
            t0 = time.perf_counter()
            for i in idx:
                ds[int(i)]
            times[k].append((time.perf_counter() - t0) / len(idx) * 1e3)
    return [(k, statistics.median(v)) for k, v in times.items()]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", type=Path, default=ROOT / "datasets" / "gcvrl_adroit_door")
    p.add_argument("--repo-id", default="lerobot_gcvrl/gcvrl_adroit_door")
    p.add_argument("--task", default="door")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--steps", type=int, default=40, help="lerobot-train steps per run")
    p.add_argument("--log-freq", type=int, default=10)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--variants", default=DEFAULT_VARIANTS,
                   help=f"comma list of {', '.join([*TRAIN_VARIANTS, *INLOOP_VARIANTS])}")
    p.add_argument("--inloop-config", default="configs/door/b_bc_cpu.json")
    p.add_argument("--inloop-steps", type=int, default=40, help="BC steps of the in-loop run at the dataset's size")
    p.add_argument("--inloop-small-size", type=int, default=64)
    p.add_argument("--inloop-small-steps", type=int, default=200)
    p.add_argument("--policy-args", default="--policy.horizon=3 --policy.bf16_autocast=true "
                   "--policy.drop_n_last_frames=3",
                   help="policy flags given to both trainers (default: the CPU configs' policy)")
    p.add_argument("--items", type=int, default=48, help="items per dataset-item timing (0: skip that table)")
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = p.parse_args()
    args.dataset = args.dataset.resolve()
    args.policy_args = args.policy_args.split()
    args.image_size = _dataset_image_size(args.dataset)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = set(variants) - set(TRAIN_VARIANTS) - set(INLOOP_VARIANTS)
    if unknown:
        p.error(f"unknown variants {sorted(unknown)}")

    results: dict[str, list[dict]] = {v: [] for v in variants}
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory(prefix="bench_lerobot_train_") as tmp:
        for r in range(args.rounds):
            order = variants if r % 2 == 0 else variants[::-1]  # alternate, so drifts in load hit both ends
            for v in order:
                fn = run_inloop if v in INLOOP_VARIANTS else run_lerobot_train
                res = fn(v, args, Path(tmp))
                results[v].append(res)
                loads.append(os.getloadavg()[0])
                print(f"  round {r + 1} {v:14s} {res['s_per_step']:.3f} s/step (load {loads[-1]:.2f})", flush=True)
    items = bench_items(args) if args.items else []

    ref_name = "inloop" if "inloop" in results else None
    ref = statistics.median(x["s_per_step"] for x in results[ref_name]) if ref_name else None
    desc = {
        "before": "lerobot-train, tdmpc windows (before), torchcodec, 0 workers",
        "before_w1": "lerobot-train, tdmpc windows (before), torchcodec, 1 worker",
        "after": "lerobot-train, bc windows, torchcodec, 0 workers",
        "after_w1": "lerobot-train, bc windows, torchcodec, 1 worker",
        "after_pyav": "lerobot-train, bc windows, pyav, 0 workers",
        "after_pyav_w1": "lerobot-train, bc windows, pyav, 1 worker",
        "inloop": f"lerobot-gcvrl-train phase-1 BC step, {args.image_size} px",
        "inloop_small": f"lerobot-gcvrl-train phase-1 BC step, {args.inloop_small_size} px (reference)",
    }
    print(f"\nBC s/step, {args.dataset.name} ({args.image_size} px), B={args.batch_size}, "
          f"policy {' '.join(args.policy_args)}, OMP_NUM_THREADS={_env()['OMP_NUM_THREADS']}, "
          f"{args.rounds} rounds (median), load average {min(loads):.1f}-{max(loads):.1f}")
    print(f"| variant | s/step | update s | data s | x in-loop ({args.image_size} px) |")
    print("|---|---|---|---|---|")
    table = []
    for v in variants:
        s = statistics.median(x["s_per_step"] for x in results[v])
        u = statistics.median(x["updt_s"] for x in results[v])
        d = statistics.median(x["data_s"] for x in results[v])
        ratio = s / ref if ref else float("nan")
        table.append({"variant": v, "what": desc[v], "s_per_step": s, "updt_s": u, "data_s": d, "x_inloop": ratio,
                      "runs": results[v]})
        fmt = (lambda x: "-" if x != x else f"{x:.3f}")  # noqa: E731
        print(f"| {desc[v]} | {s:.3f} | {fmt(u)} | {fmt(d)} | {ratio:.2f} |")
    if items:
        print("\n| dataset item (LeRobotDataset, uint8) | ms/item |\n|---|---|")
        for k, ms in items:
            print(f"| {k} | {ms:.1f} |")
    if args.json:
        args.json.write_text(json.dumps({"table": table, "items_ms": dict(items), "load_avg": loads,
                                         "args": {k: str(v) for k, v in vars(args).items()}}, indent=2))


if __name__ == "__main__":
    main()

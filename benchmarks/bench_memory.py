"""Peak memory of one paper-scale update on CPU: 224 px, frame stack 2, B=256, H=5, bf16 autocast (and fp32).

Each variant runs in a fresh process; prints the peak RSS of the update (after the model and the batch exist) and of
the process, and how big the batch itself is: uint8 windows with one goal per sample (what the replay buffer hands
the policy) or float32 windows with the goal repeated per frame (what LeRobot's dataset loader gives).

    .venv/bin/python benchmarks/bench_memory.py
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path


def uint8_batch(bt) -> dict:
    """bench_tdmpc's batch as the replay buffer makes it, built without a float copy."""
    import torch

    t = bt.FS + bt.H
    batch = {"observation.images.image": torch.randint(0, 256, (bt.B, t, 3, bt.IMG, bt.IMG), dtype=torch.uint8),
             "observation.images.goal": torch.randint(0, 256, (bt.B, 3, bt.IMG, bt.IMG), dtype=torch.uint8),
             "observation.state": torch.randn(bt.B, t, bt.S), "action": torch.rand(bt.B, bt.H, bt.A) * 2 - 1,
             "next.reward": -torch.ones(bt.B, bt.H), "action_is_pad": torch.zeros(bt.B, bt.H, dtype=torch.bool),
             "next.reward_is_pad": torch.zeros(bt.B, bt.H, dtype=torch.bool),
             "observation.images.image_is_pad": torch.zeros(bt.B, t, dtype=torch.bool)}
    return batch


def child(bf16: bool, layout: str) -> dict:
    import torch

    sys.path.insert(0, str(Path(__file__).parent))
    import bench_tdmpc as bt

    bt.IMG, bt.B, bt.H = 224, 256, 5
    torch.set_num_threads(1)
    pol = bt.ours_policy(bf16_autocast=bf16, horizon=5)
    batch = uint8_batch(bt) if layout == "uint8" else bt.ours_batch()
    batch_bytes = sum(v.numel() * v.element_size() for v in batch.values())
    opt = torch.optim.Adam(pol.get_optim_params(), lr=3e-4)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    loss, _ = pol.forward(dict(batch))
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"bf16": bf16, "layout": layout, "batch_gib": batch_bytes / 2**30, "rss_before_gib": before / 2**20,
            "peak_rss_gib": peak / 2**20, "update_extra_gib": (peak - before) / 2**20}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(json.dumps(child(sys.argv[2] == "bf16", sys.argv[3])))
        return
    print("| update (224 px, B=256, H=5) | batch | batch size | RSS before | peak RSS | added by the update |")
    print("|---|---|---:|---:|---:|---:|")
    names = {"uint8": "uint8 windows, one goal per sample (replay buffer)",
             "float32": "float32 windows, goal per frame (LeRobot loader)"}
    for mode in ("bf16", "fp32"):
        for layout in ("uint8", "float32"):
            r = subprocess.run([sys.executable, __file__, "--child", mode, layout], capture_output=True, text=True)
            if r.returncode != 0:
                print(f"| {mode} | {names[layout]} | failed: {r.stderr.strip().splitlines()[-1]} |")
                continue
            d = json.loads(r.stdout.strip().splitlines()[-1])
            print(f"| {mode} | {names[layout]} | {d['batch_gib']:.2f} GiB | {d['rss_before_gib']:.2f} GiB | "
                  f"{d['peak_rss_gib']:.2f} GiB | {d['update_extra_gib']:.2f} GiB |", flush=True)


if __name__ == "__main__":
    main()

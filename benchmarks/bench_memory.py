"""Peak memory of one paper-scale update on CPU: 224 px, frame stack 2, B=256, H=5, bf16 autocast (and fp32).

Each variant runs in a fresh process; prints the peak RSS of the update (after the model and the batch exist) and of
the process, and how big the batch itself is (float32 windows, as the policy's forward receives them today).

    .venv/bin/python benchmarks/bench_memory.py
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path


def child(bf16: bool) -> dict:
    import torch

    sys.path.insert(0, str(Path(__file__).parent))
    import bench_tdmpc as bt

    bt.IMG, bt.B, bt.H = 224, 256, 5
    torch.set_num_threads(1)
    pol = bt.ours_policy(bf16_autocast=bf16, horizon=5)
    batch = bt.ours_batch()
    batch_bytes = sum(v.numel() * v.element_size() for v in batch.values())
    opt = torch.optim.Adam(pol.get_optim_params(), lr=3e-4)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    loss, _ = pol.forward(dict(batch))
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"bf16": bf16, "batch_gib": batch_bytes / 2**30, "rss_before_gib": before / 2**20,
            "peak_rss_gib": peak / 2**20, "update_extra_gib": (peak - before) / 2**20}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(json.dumps(child(sys.argv[2] == "bf16")))
        return
    print("| update (224 px, B=256, H=5) | batch (float32 windows) | RSS before | peak RSS | added by the update |")
    print("|---|---:|---:|---:|---:|")
    for mode in ("bf16", "fp32"):
        r = subprocess.run([sys.executable, __file__, "--child", mode], capture_output=True, text=True)
        if r.returncode != 0:
            print(f"| {mode} | failed: {r.stderr.strip().splitlines()[-1]} |")
            continue
        d = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"| {mode} | {d['batch_gib']:.2f} GiB | {d['rss_before_gib']:.2f} GiB | {d['peak_rss_gib']:.2f} GiB | "
              f"{d['update_extra_gib']:.2f} GiB |")


if __name__ == "__main__":
    main()

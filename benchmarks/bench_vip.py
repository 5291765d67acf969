"""Benchmark: VIP embedding throughput (frames/s) at 224 px on this CPU against its FLOP floor.

The floor is this machine's fp32 matmul rate, measured here (best of several 1024^3 GEMMs), divided by the
encoder's FLOPs per frame (counted by torch's FlopCounterMode): the frames/s a perfect implementation would reach.
Frames go in as uint8 224 x 224 x 3 batches through VIPEncoder.embed (preprocessing included, inference mode).

    python benchmarks/bench_vip.py [--threads 1] [--batch 32] [--repeats 3] [--in-domain outputs/vip_door]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from lerobot_gcvrl.rewards.vip_model import VIPEncoder, VIPEncoderConfig, load_vip_encoder


def matmul_gflops(n: int = 1024, repeats: int = 5) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        torch.mm(a, b)
        best = min(best, time.perf_counter() - t0)
    return 2 * n**3 / best / 1e9


def flops_per_frame(encoder: VIPEncoder) -> float:
    x = torch.zeros(1, 3, encoder.config.input_size, encoder.config.input_size)
    with FlopCounterMode(display=False) as counter, torch.inference_mode():
        encoder(x)
    return float(counter.get_total_flops())


def embed_fps(encoder: VIPEncoder, frames: np.ndarray, batch: int, repeats: int) -> float:
    encoder.embed(frames[:batch], batch_size=batch)  # warm-up
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        encoder.embed(frames, batch_size=batch)
        best = min(best, time.perf_counter() - t0)
    return len(frames) / best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=torch.get_num_threads())
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--frames", type=int, default=64, help="frames per timed pass")
    p.add_argument("--in-domain", default=None, help="in-domain checkpoint (default: random ResNet-18 at 64 px)")
    p.add_argument("--out", type=Path, default=None, help="also write the table (markdown) here")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    frames = np.random.default_rng(0).integers(0, 256, (args.frames, 224, 224, 3)).astype(np.uint8)

    rate = matmul_gflops()
    encoders = {"official VIP ResNet-50 @224 (random weights)": VIPEncoder()}
    in_domain = (
        load_vip_encoder(args.in_domain) if args.in_domain
        else VIPEncoder(VIPEncoderConfig(size=18, input_size=64, resize_ratio=1.0))
    )
    encoders[f"in-domain ResNet-{in_domain.config.size} @{in_domain.config.input_size}"] = in_domain
    lines = [
        f"CPU fp32 matmul rate (1024^3 GEMM, {args.threads} thread(s)): {rate:.1f} GFLOP/s. "
        f"Input: {args.frames} uint8 224x224 frames, batch {args.batch}, best of {args.repeats}. "
        "Machine shared with other jobs: numbers are noisy lower bounds.",
        "",
        "| encoder | GFLOP/frame | frames/s measured | frames/s floor (matmul rate / FLOPs) | % of floor |",
        "|---|---|---|---|---|",
    ]
    for name, enc in encoders.items():
        enc.eval()
        flops = flops_per_frame(enc)
        fps = embed_fps(enc, frames, args.batch, args.repeats)
        floor = rate * 1e9 / flops
        lines.append(f"| {name} | {flops / 1e9:.2f} | {fps:.1f} | {floor:.1f} | {100 * fps / floor:.0f}% |")
        print(lines[-1], flush=True)
    table = "\n".join(lines)
    print("\n" + table)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(table + "\n")


if __name__ == "__main__":
    main()

"""Benchmark: what prioritized replay (--online.prioritized_replay=true) costs per update, side by side with uniform
sampling, on buffers of CPU-scale sizes (64 px, door's state/action sizes).

Per batch of B windows: uniform `sample`, prioritized `sample` (draw by priority + importance weights) and
`update_priorities`, each the median of --repeats calls, in one process. Compare with one update of the CPU config
(~90 ms on one core, benchmarks/bench_loop.py).

    .venv/bin/python benchmarks/bench_replay.py --frames 20000 100000 --batch 64
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from lerobot_gcvrl.online.buffer import Prioritized, SequenceBuffer
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec

IMG = "observation.images.image"
SPEC = WindowSpec(observation=(-1, 0, 1, 2, 3), action=(0, 1, 2), reward=(0, 1, 2))  # frame_stack 2, H 3


def filled_buffer(frames: int, episode_length: int = 100, size: int = 64) -> SequenceBuffer:
    buf = SequenceBuffer(frames, [IMG], (3, size, size), state_dim=30, action_dim=28)
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (episode_length, 3, size, size), dtype=np.uint8)
    for _ in range(frames // episode_length):
        buf.add_episode({IMG: images}, np.zeros((episode_length, 30), np.float32),
                        np.zeros((episode_length, 28), np.float32), np.zeros(episode_length, np.float32),
                        goal=images[0])
    buf.update_priorities(buf.live_frames(), rng.exponential(1.0, len(buf)))
    return buf


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, nargs="+", default=[20_000, 100_000])
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--repeats", type=int, default=50)
    args = p.parse_args()
    torch.set_num_threads(1)
    per = Prioritized()
    print(f"# {platform.processor() or platform.machine()}, torch {torch.__version__}, batch {args.batch}, "
          f"median of {args.repeats}")
    print("| buffer frames | uniform sample (ms) | prioritized sample (ms) | update_priorities (ms) "
          "| PER overhead (ms) |")
    print("|---:|---:|---:|---:|---:|")
    for frames in args.frames:
        buf = filled_buffer(frames)
        rng = np.random.default_rng(1)
        uniform = median_ms(lambda: buf.sample(args.batch, SPEC, rng, drop_n_last_frames=3), args.repeats)
        prioritized = median_ms(lambda: buf.sample(args.batch, SPEC, rng, 3, per), args.repeats)
        idx = rng.integers(0, frames, args.batch)
        update = median_ms(lambda: buf.update_priorities(idx, rng.exponential(1.0, args.batch)), args.repeats)
        print(f"| {frames} | {uniform:.2f} | {prioritized:.2f} | {update:.3f} | {prioritized + update - uniform:.2f} |")


if __name__ == "__main__":
    main()

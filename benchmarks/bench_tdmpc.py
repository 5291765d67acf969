"""Benchmark: gcvrl_tdmpc vs LeRobot 0.6.1's TDMPCPolicy on CPU, at MoDem's Adroit shapes.

One train update (forward + backward + clip + Adam step + EMA) at 84 px, frame stack 2, B=256, H=5, 30-d state, 28-d
action; one MPPI action (512 samples + 25 prior trajectories, 8 iterations, H=5) for one env. Each time is also given as
a fraction of its FLOP floor: FLOPs (counted with torch.utils.flop_counter: matmuls + convs, forward and backward)
divided by the matmul rate measured here with the same threads (fp32, or bf16 for the bf16 rows).

    .venv/bin/python benchmarks/bench_tdmpc.py --threads 1 --iters 3
    .venv/bin/python benchmarks/bench_tdmpc.py --threads 1 --iters 3 --skip-mppi --malloc-tuned
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from datetime import date

import torch
from torch.utils.flop_counter import FlopCounterMode

S, A, IMG, B, H, FS = 30, 28, 84, 256, 5, 2


def matmul_rate(dtype: torch.dtype, n: int = 1024, reps: int = 10) -> float:
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    for _ in range(3):
        a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t)


def count_flops(fn) -> float:
    with FlopCounterMode(display=False) as counter:
        fn()
    return float(counter.get_total_flops())


def timed(fn, iters: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    best = []
    for _ in range(iters):
        t = time.perf_counter()
        fn()
        best.append(time.perf_counter() - t)
    return sorted(best)[len(best) // 2]  # median


# ------------------------------------------------------------------ ours
def ours_policy(**overrides):
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    overrides = {"device": "cpu", **overrides}
    cfg = GCVRLTDMPCConfig(
        push_to_hub=False,
        input_features={
            "observation.images.image": PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
            "observation.images.goal": PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
            "observation.state": PolicyFeature(FeatureType.STATE, (S,)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (A,))},
        **overrides,
    )
    policy = GCVRLTDMPCPolicy(cfg)
    policy.set_training_step(10**6)  # full horizon 5
    return policy


def ours_batch():
    t = FS + H
    return {
        "observation.images.image": torch.rand(B, t, 3, IMG, IMG),
        "observation.images.goal": torch.rand(B, t, 3, IMG, IMG),
        "observation.state": torch.randn(B, t, S),
        "action": torch.rand(B, H, A) * 2 - 1,
        "next.reward": -torch.ones(B, H),
        "action_is_pad": torch.zeros(B, H, dtype=torch.bool),
        "next.reward_is_pad": torch.zeros(B, H, dtype=torch.bool),
        "observation.images.image_is_pad": torch.zeros(B, t, dtype=torch.bool),
    }


def ours_obs(n_env=1):
    return {
        "observation.images.image": torch.rand(n_env, 3, IMG, IMG),
        "observation.images.goal": torch.rand(n_env, 3, IMG, IMG),
        "observation.state": torch.randn(n_env, S),
    }


# ------------------------------------------------------------------ LeRobot
def lerobot_policy(**overrides):
    from lerobot.configs import FeatureType, PolicyFeature
    from lerobot.policies.tdmpc.configuration_tdmpc import TDMPCConfig
    from lerobot.policies.tdmpc.modeling_tdmpc import TDMPCPolicy

    overrides = {"device": "cpu", **overrides}
    cfg = TDMPCConfig(
        push_to_hub=False,
        input_features={
            "observation.image": PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),  # no frame stack in LeRobot
            "observation.state": PolicyFeature(FeatureType.STATE, (S,)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (A,))},
        n_action_repeats=1,  # plan on every call
        **overrides,
    )
    return TDMPCPolicy(cfg)


def lerobot_batch():
    t = H + 1
    return {
        "observation.image": torch.rand(B, t, 3, IMG, IMG),
        "observation.state": torch.randn(B, t, S),
        "action": torch.rand(B, H, A) * 2 - 1,
        "next.reward": -torch.ones(B, H),
        "index": torch.arange(B),
        "observation.state_is_pad": torch.zeros(B, t, dtype=torch.bool),
        "action_is_pad": torch.zeros(B, H, dtype=torch.bool),
        "next.reward_is_pad": torch.zeros(B, H, dtype=torch.bool),
    }


def lerobot_obs():
    return {"observation.image": torch.rand(1, 3, IMG, IMG), "observation.state": torch.randn(1, S)}


# ------------------------------------------------------------------ runners
def update_fn(policy, make_batch, params):
    opt = torch.optim.Adam(params, lr=3e-4)
    policy.train()
    batch = make_batch()

    def step():
        loss, _ = policy.forward(dict(batch))  # LeRobot's forward transposes the dict's tensors in place
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 10.0)
        opt.step()
        policy.update()

    def flops_only():
        loss, _ = policy.forward(dict(batch))
        loss.backward()
        opt.zero_grad(set_to_none=True)

    return step, flops_only


def act_fn(policy, make_obs):
    policy.eval()
    obs = make_obs()

    def act():
        policy.reset()
        with torch.inference_mode():
            policy.select_action(dict(obs))

    return act


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--iters", type=int, default=3)
    parser.add_argument("--skip-lerobot", action="store_true")
    parser.add_argument("--compile", action="store_true", help="also try torch.compile on our MPPI rollout")
    parser.add_argument("--skip-mppi", action="store_true", help="train updates only")
    parser.add_argument(
        "--malloc-tuned",
        action="store_true",
        help="re-run with glibc malloc keeping freed memory (no mmap/trim of big blocks): on this VM page faults of "
        "fresh 100 MB activations cost ~30-45%% of an update, for every policy alike",
    )
    args = parser.parse_args()
    if args.malloc_tuned and "MALLOC_MMAP_THRESHOLD_" not in os.environ:
        env = dict(os.environ, MALLOC_MMAP_THRESHOLD_=str(2**32), MALLOC_TRIM_THRESHOLD_=str(2**36))
        os.execve(sys.executable, [sys.executable, *sys.argv], env)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    import lerobot_gcvrl  # noqa: F401

    rate32, rate16 = matmul_rate(torch.float32), matmul_rate(torch.bfloat16)
    rows = []

    def add(name, fn, flop_fn, rate, iters=args.iters, flops=None):
        flops = count_flops(flop_fn) if flops is None else flops
        sec = timed(fn, iters)
        rows.append((name, sec, flops, flops / rate / sec))
        print(f"  {name}: {sec:.3f} s", flush=True)

    # --- train update
    for name, kw in (
        ("ours update fp32, NCHW", dict(channels_last=False)),
        ("ours update fp32, channels_last", dict(channels_last=True)),
        ("ours update bf16 autocast, NCHW", dict(channels_last=False, bf16_autocast=True)),
        ("ours update bf16 autocast, channels_last", dict(channels_last=True, bf16_autocast=True)),
        # before 2026-12-24 R's and Q's last layers ran bf16 too: what their fp32 (the default) costs
        ("ours update bf16 autocast, channels_last, R/Q out bf16",
         dict(channels_last=True, bf16_autocast=True, fp32_value_out=False)),
    ):
        pol = ours_policy(**kw)
        step, fl = update_fn(pol, ours_batch, list(pol.get_optim_params()))
        flops = None
        if kw.get("bf16_autocast"):  # same computation as fp32; count there (the counter misses fused oneDNN convs)
            twin = ours_policy(**dict(kw, bf16_autocast=False))
            flops = count_flops(update_fn(twin, ours_batch, list(twin.get_optim_params()))[1])
            del twin
        add(name, step, fl, rate16 if kw.get("bf16_autocast") else rate32, flops=flops)
        del pol
    if not args.skip_lerobot:
        for name, kw in (
            ("LeRobot update, defaults (5 Qs + V)", {}),
            ("LeRobot update, 2 Qs + V", dict(q_ensemble_size=2)),
        ):
            pol = lerobot_policy(**kw)
            params = [p for p in pol.parameters() if p.requires_grad]
            step, fl = update_fn(pol, lerobot_batch, params)
            add(name, step, fl, rate32)
            del pol

    # --- one MPPI action (512 + 25 samples x 8 iterations, H=5)
    n_mppi = max(args.iters, 5)
    for name, kw in () if args.skip_mppi else (
        ("ours MPPI fp32", {}),
        ("ours MPPI bf16 autocast", dict(bf16_autocast=True)),
        ("ours MPPI bf16 autocast, R/Q out bf16", dict(bf16_autocast=True, fp32_value_out=False)),
    ):
        pol = ours_policy(**kw)
        fn = act_fn(pol, ours_obs)
        add(name, fn, fn, rate16 if kw else rate32, iters=n_mppi)
    if not args.skip_mppi:
        pol = ours_policy()
        fn4 = act_fn(pol, lambda: ours_obs(4))
        add("ours MPPI fp32, 4 envs batched (total)", fn4, fn4, rate32, iters=n_mppi)
    if args.compile and not args.skip_mppi:
        from lerobot_gcvrl.policies.gcvrl_tdmpc import planner

        pol = ours_policy()
        planner.estimate_value = torch.compile(planner.estimate_value, dynamic=False)
        fn = act_fn(pol, ours_obs)
        t0 = time.perf_counter()
        fn()
        print(f"  compile warmup {time.perf_counter() - t0:.1f} s")
        add("ours MPPI fp32, torch.compile(estimate_value)", fn, fn, rate32, iters=n_mppi)
    if not args.skip_lerobot and not args.skip_mppi:
        for name, kw in (
            ("LeRobot select_action, defaults (6 x 563, 5 Qs)", {}),
            (
                "LeRobot select_action, equal budget (8 x 537, 5 Qs)",
                dict(cem_iterations=8, n_gaussian_samples=512, n_pi_samples=25, n_elites=64),
            ),
            (
                "LeRobot select_action, equal budget, 2 Qs",
                dict(cem_iterations=8, n_gaussian_samples=512, n_pi_samples=25, n_elites=64, q_ensemble_size=2),
            ),
        ):
            pol = lerobot_policy(**kw)
            fn = act_fn(pol, lerobot_obs)
            add(name, fn, fn, rate32, iters=n_mppi)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print()
    print(
        f"{date.today()} | {platform.processor() or platform.machine()} | torch {torch.__version__} | "
        f"threads {args.threads} | load avg {load:.2f} (machine shared with other jobs) | "
        f"malloc {'tuned' if 'MALLOC_MMAP_THRESHOLD_' in os.environ else 'default'} | "
        f"matmul fp32 {rate32 / 1e9:.0f} GFLOP/s, bf16 {rate16 / 1e9:.0f} GFLOP/s"
    )
    print()
    print("| what | time (s) | GFLOP | fraction of FLOP floor |")
    print("|---|---:|---:|---:|")
    for name, sec, flops, frac in rows:
        print(f"| {name} | {sec:.3f} | {flops / 1e9:.1f} | {frac:.0%} |")
    times = {r[0]: r[1] for r in rows}
    if not args.skip_lerobot:
        lr_up = times["LeRobot update, defaults (5 Qs + V)"]
        print()
        print(
            f"update speed-up vs LeRobot defaults: fp32 {lr_up / times['ours update fp32, channels_last']:.2f}x "
            f"(NCHW {lr_up / times['ours update fp32, NCHW']:.2f}x), "
            f"bf16 {lr_up / times['ours update bf16 autocast, channels_last']:.2f}x "
            f"(NCHW {lr_up / times['ours update bf16 autocast, NCHW']:.2f}x) (bar 2x; channels_last is the default)"
        )
        if not args.skip_mppi:
            lr_act = times["LeRobot select_action, equal budget (8 x 537, 5 Qs)"]
            best_act = min(v for k, v in times.items() if k.startswith("ours MPPI") and "4 envs" not in k)
            print(f"MPPI speed-up vs LeRobot at equal budget: fp32 {lr_act / times['ours MPPI fp32']:.2f}x, "
                  f"best {lr_act / best_act:.2f}x (bar 4x)")


if __name__ == "__main__":
    main()

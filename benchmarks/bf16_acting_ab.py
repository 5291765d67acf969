"""Does bf16 rounding cost acting? One checkpoint, the same held-out episodes (env seed and torch seed) acted in fp32
and with bf16 autocast's rounding, paired, enough episodes to tell 5 % from 10 %.

On a CPU without native bf16 the bf16 arm is `BF16Rounding` (precision.py): every matmul / conv rounds its operands
and its result to bf16 in fp32, which equals PyTorch's bf16 autocast kernels up to their fp32 summation order (the
check at start prints how close on this CPU). With --native-bf16 on a CPU or GPU that has it, the bf16 arm is the
policy's own `bf16_autocast` instead. Episodes run in chunks of --chunk (planned as one batch), both arms per chunk,
torch seeded with the chunk's first seed; each chunk's rows are appended to --out's episodes.csv, so a killed run
resumes at its next chunk. The table: successes per arm with Wilson 95 % CIs, the discordant pairs and McNemar's
exact p, Fisher's exact p; and the return per arm with the paired difference's Student-t 95 % CI and Wilcoxon's
signed-rank p (the measure for a DMControl checkpoint, `--env.type=dmc`, which has no success). --arms adds
arms: bf16_fp32_value_out (R's and Q's last layers fp32, the policy's default since 2026-12-24) and, emulated only,
bf16_fp32_heads (R and Q fp32) and bf16_heads_only (all but R and Q fp32), to find where the rounding costs; each is
compared with fp32 on the same seeds.

    .venv/bin/python benchmarks/bf16_acting_ab.py --policy policies/door_d_balanced --episodes 440 \\
        --out results/fidelity/bf16_acting
    .venv/bin/python benchmarks/bf16_acting_ab.py --episodes 20 --out results/fidelity/bf16_acting_cartpole \\
        --policy <cartpole run>/checkpoints/012500/pretrained_model
"""

import argparse
import contextlib
import json
import sys
from pathlib import Path

import gymnasium as gym
import torch
import torch.nn.functional as F
from scipy.stats import binomtest, fisher_exact, wilcoxon

import lerobot_gcvrl  # noqa: F401  (registers gcvrl_adroit and gcvrl_tdmpc)
from lerobot_gcvrl.machine import machine_description
from lerobot_gcvrl.online.csv_log import append_csv, read_csv
from lerobot_gcvrl.online.rollout import PolicyActor, evaluate
from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import BF16Rounding
from lerobot_gcvrl.shipping.evaluate import HELD_OUT_SEED
from lerobot_gcvrl.shipping.source import env_config
from lerobot_gcvrl.stats import mean_ci, wilson_interval

# Each arm: (WorldModel modules left fp32, fp32_value_out); None = all fp32. "bf16" is bf16 autocast as the Fig. 3
# cells ran it; "bf16_fp32_value_out" the shipped default (R's and Q's last layers fp32); the other two locate the cost.
ARMS = {"fp32": None, "bf16": ((), False), "bf16_fp32_value_out": ((), True),
        "bf16_fp32_heads": (("q", "reward"), False), "bf16_heads_only": (("encoder", "dynamics", "pi_net"), False)}
FIELDS = ("arm", "seed", "success", "return", "first_success_step")


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default="policies/door_d_balanced", help="a pretrained_model folder")
    p.add_argument("--episodes", type=int, default=440, help="per arm (440: 80 %% power for 5 %% vs 10 %%)")
    p.add_argument("--seed", type=int, default=HELD_OUT_SEED, help="episode i uses seed + i")
    p.add_argument("--chunk", type=int, default=10, help="episodes planned as one batch")
    p.add_argument("--arms", nargs="+", default=["fp32", "bf16"], choices=list(ARMS),
                   help="bf16_fp32_value_out: R's and Q's last layers fp32 (the default); bf16_fp32_heads: R and Q "
                        "fp32; bf16_heads_only: only R and Q rounded")
    p.add_argument("--native-bf16", action="store_true", help="bf16 arm = the policy's bf16_autocast (native bf16)")
    p.add_argument("--out", type=Path, required=True, help="folder for episodes.csv and summary.json")
    p.add_argument("--report", action="store_true", help="only print the table of what --out holds")
    return p.parse_args()


def emulation_check() -> str:
    """How close BF16Rounding is to PyTorch's own bf16 autocast on this CPU (a linear layer of the planner's shape)."""
    g = torch.Generator().manual_seed(0)
    x, w = torch.randn(3072, 512, generator=g), torch.randn(512, 512, generator=g) / 23
    b = torch.randn(512, generator=g)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        native = F.linear(x, w, b).float()
    with BF16Rounding():
        emulated = F.linear(x, w, b)
    fp32 = F.linear(x, w, b)
    return (f"BF16Rounding vs torch bf16 autocast on this CPU: {(emulated == native).float().mean():.4%} of outputs "
            f"equal, max |diff| {(emulated - native).abs().max():.2g} "
            f"(fp32 vs autocast: {(fp32 - native).abs().max():.2g})")


def plain_env_config(train_cfg: dict):
    """The checkpoint's env without videos: an Adroit task as the shipped cards evaluate it, or its DMControl task."""
    env = train_cfg["env"]
    if env.get("type") == "dmc":
        from lerobot_gcvrl.envs.configs import DMCEnvConfig

        return DMCEnvConfig(task=env["task"], action_repeat=env["action_repeat"], episode_length=env["episode_length"])
    return env_config(train_cfg)


def load(policy_dir: Path, native_bf16: bool, n_envs: int):
    """The policy (eval mode), its processors and n_envs envs, as the shipped card's evaluation makes them."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies import make_policy, make_pre_post_processors

    train_cfg = json.loads((policy_dir / "train_config.json").read_text())
    cfg = PreTrainedConfig.from_pretrained(policy_dir)
    cfg.pretrained_path = policy_dir
    plain_env = plain_env_config(train_cfg)
    policy = make_policy(cfg, env_cfg=plain_env)
    if native_bf16 and not policy.use_bf16:
        sys.exit("--native-bf16: this device has no native bf16 (policy.use_bf16 resolves to False); drop the flag")
    pre, post = make_pre_post_processors(cfg, pretrained_path=policy_dir)
    envs = [gym.make(plain_env.gym_id, disable_env_checker=True, **plain_env.gym_kwargs) for _ in range(n_envs)]
    return policy, PolicyActor(policy, pre, post), envs


def run_chunk(policy, actor, envs, arm: str, seed: int, n: int, native_bf16: bool) -> list[dict]:
    """n episodes from `seed` in one arm, torch seeded with `seed` (every arm sees the same planner noise draws)."""
    policy.config.bf16_autocast = arm != "fp32" and native_bf16
    torch.manual_seed(seed)
    fp32_names, fp32_value_out = ARMS[arm] or ((), True)
    policy.model.fp32_value_out = fp32_value_out
    emulate = ARMS[arm] is not None and not native_bf16
    modules = [getattr(policy.model, name) for name in fp32_names]
    with BF16Rounding(fp32_modules=modules) if emulate else contextlib.nullcontext():
        result = evaluate(envs, actor, n, seed, desc=f"{arm} {seed}")
    return [{"arm": arm, **{k: e[k] for k in FIELDS[1:]}} for e in result["episodes"]]


def read_rows(path: Path) -> list[dict]:
    return read_csv(path) if path.exists() else []


def report(rows: list[dict]) -> dict:
    """Per-arm successes (Wilson CIs) and mean return over the seeds every arm finished; each bf16 arm against fp32:
    McNemar's and Fisher's exact p, the paired return difference (Student-t 95 % CI) and Wilcoxon's p."""
    arms = [arm for arm in ARMS if any(r["arm"] == arm for r in rows)]
    success = {arm: {int(r["seed"]): r["success"] in ("True", "1", True) for r in rows if r["arm"] == arm}
               for arm in arms}
    ret = {arm: {int(r["seed"]): float(r["return"]) for r in rows if r["arm"] == arm} for arm in arms}
    seeds = sorted(set.intersection(*(set(success[arm]) for arm in arms))) if arms else []
    n = len(seeds)
    wins = {arm: sum(success[arm][s] for s in seeds) for arm in arms}
    means = {arm: mean_ci([ret[arm][s] for s in seeds]) if n else (float("nan"),) * 2 for arm in arms}
    print("\n| arm | successes | rate | Wilson 95 % CI | mean return (95 % CI) |\n|---|---|---|---|---|")
    for arm in arms:
        lo, hi = wilson_interval(wins[arm], n) if n else (0.0, 0.0)
        m, h = means[arm]
        print(f"| {arm} | {wins[arm]}/{n} | {wins[arm] / max(n, 1):.1%} | {lo:.1%}-{hi:.1%} | "
              f"{m:.1f} ({m - h:.1f} to {m + h:.1f}) |")
    vs = {arm: against_fp32(success, ret, arm, seeds) for arm in arms if arm != "fp32" and "fp32" in arms}
    return {"n_paired": n, "successes": wins, "mean_return": {arm: means[arm][0] for arm in arms}, "vs_fp32": vs}


def against_fp32(success: dict, ret: dict, arm: str, seeds: list[int]) -> dict:
    """One arm against fp32 on the same seeds: discordant successes, exact tests, paired return difference."""
    n = len(seeds)
    both = sum(success["fp32"][s] and success[arm][s] for s in seeds)
    only_fp32 = sum(success["fp32"][s] and not success[arm][s] for s in seeds)
    only_arm = sum(success[arm][s] and not success["fp32"][s] for s in seeds)
    wins = {a: sum(success[a][s] for s in seeds) for a in ("fp32", arm)}
    mcnemar = binomtest(only_fp32, only_fp32 + only_arm).pvalue if only_fp32 + only_arm else 1.0
    fisher = fisher_exact([[wins["fp32"], n - wins["fp32"]], [wins[arm], n - wins[arm]]]).pvalue if n else 1.0
    diff = [ret[arm][s] - ret["fp32"][s] for s in seeds]
    d_mean, d_half = mean_ci(diff) if diff else (float("nan"),) * 2
    nonzero = [d for d in diff if d != 0]
    wilcoxon_p = float(wilcoxon(nonzero).pvalue) if len(nonzero) > 1 else 1.0
    print(f"\n{arm} vs fp32: both succeed {both}, only fp32 {only_fp32}, only {arm} {only_arm}; McNemar exact p = "
          f"{mcnemar:.3g}, Fisher exact p = {fisher:.3g}; return {arm} - fp32 {d_mean:+.1f} (95 % CI "
          f"{d_mean - d_half:+.1f} to {d_mean + d_half:+.1f}), Wilcoxon signed-rank p = {wilcoxon_p:.3g}")
    return {"only_fp32": only_fp32, f"only_{arm}": only_arm, "mcnemar_p": mcnemar, "fisher_p": fisher,
            "return_diff": d_mean, "return_diff_ci95": [d_mean - d_half, d_mean + d_half], "wilcoxon_p": wilcoxon_p}


def main() -> None:
    args = parse_args()
    if args.native_bf16 and set(args.arms) - {"fp32", "bf16", "bf16_fp32_value_out"}:
        sys.exit("--native-bf16 runs the arms fp32, bf16 and bf16_fp32_value_out only (no per-module switch)")
    args.out.mkdir(parents=True, exist_ok=True)
    csv_path = args.out / "episodes.csv"
    if args.report:
        report(read_rows(csv_path))
        return
    torch.set_num_threads(1)
    if not args.native_bf16:
        print(emulation_check())
    policy, actor, envs = load(Path(args.policy), args.native_bf16, args.chunk)
    done = {(r["arm"], int(r["seed"])) for r in read_rows(csv_path)}
    for start in range(args.seed, args.seed + args.episodes, args.chunk):
        n = min(args.chunk, args.seed + args.episodes - start)
        for arm in args.arms:
            if (arm, start) not in done:
                for row in run_chunk(policy, actor, envs[:n], arm, start, n, args.native_bf16):
                    append_csv(csv_path, row, list(FIELDS))
        print(f"seeds {start}-{start + n - 1} done", flush=True)
    summary = report(read_rows(csv_path))
    summary.update(policy=str(args.policy), seed=args.seed, arms={a: ARMS[a] for a in args.arms},
                   bf16="native autocast" if args.native_bf16 else "BF16Rounding (emulated)",
                   machine=machine_description())
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()

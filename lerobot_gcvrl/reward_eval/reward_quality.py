"""Is the VIP reward real? Two numbers per reward model, plus a plot.

- value-order correlation: Spearman rho between V(s_t; g) and t along successful episodes (1 = the value rises
  monotonically towards the goal), averaged over episodes;
- success gap: mean V at success frames (of successful episodes) minus mean V at random-policy frames, raw and
  in units of the standard deviation of V over all those frames (`gap_z`, comparable across encoders whose
  embedding scales differ).
Spearman is computed here with numpy ranks (average ranks for ties); scipy is not a dependency.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_gcvrl.rewards.vip_reward import VIPReward


def rankdata(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of a 1-d array, ties getting the average of their ranks (scipy.stats.rankdata 'average')."""
    x = np.asarray(x, dtype=np.float64).ravel()
    order = np.argsort(x, kind="mergesort")
    sorted_x = x[order]
    # Boundaries of runs of equal values.
    boundaries = np.flatnonzero(np.r_[True, sorted_x[1:] != sorted_x[:-1], True])
    ranks_sorted = np.empty(len(x))
    for lo, hi in zip(boundaries[:-1], boundaries[1:]):
        ranks_sorted[lo:hi] = 0.5 * (lo + 1 + hi)  # mean of ranks lo+1..hi
    ranks = np.empty(len(x))
    ranks[order] = ranks_sorted
    return ranks


def spearman_rho(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation of two equal-length 1-d arrays (nan when either is constant)."""
    x, y = np.asarray(x).ravel(), np.asarray(y).ravel()
    if len(x) != len(y) or len(x) < 2:
        raise ValueError(f"Need two arrays of equal length >= 2, got {len(x)} and {len(y)}.")
    rx, ry = rankdata(x), rankdata(y)
    rx, ry = rx - rx.mean(), ry - ry.mean()
    denom = np.sqrt((rx**2).sum() * (ry**2).sum())
    return float((rx * ry).sum() / denom) if denom > 0 else float("nan")


def value_order_rho(values: np.ndarray) -> float:
    """Spearman rho of V(s_t; g) against t."""
    return spearman_rho(values, np.arange(len(values)))


@dataclass
class Clip:
    """What a reward is judged on: uint8 frames (T, H, W, 3), their goal image (H, W, 3), per-frame success (T,).
    Made from dataset episodes, env rollouts (`envs.rollout.Episode`) or rendered states (`eval_episodes`)."""

    frames: np.ndarray
    goal: np.ndarray
    success: np.ndarray | None = None
    source: str = ""


@dataclass
class RewardQuality:
    rho_mean: float
    rho_std: float
    rho_per_episode: list[float]
    gap: float
    gap_z: float
    success_value_mean: float
    random_value_mean: float
    success_curves: list[np.ndarray]  # V(s_t; g) along each successful episode
    # rho over the approach only (frames up to the first success frame): free of the plateau after success, where
    # the scene barely changes and rank order is mostly noise.
    rho_until_success: float = float("nan")

    def row(self) -> dict[str, float]:
        return {
            "rho": self.rho_mean, "rho_std": self.rho_std, "rho_until_success": self.rho_until_success,
            "gap": self.gap, "gap_z": self.gap_z,
        }


def evaluate_reward_quality(
    reward: VIPReward, successful: list[Clip], random_policy: list[Clip]
) -> RewardQuality:
    """rho along successful episodes and the success-vs-random value gap for one reward model."""
    if not successful:
        raise ValueError("Need at least one successful episode.")
    curves, rhos, rhos_approach, success_values = [], [], [], []
    for ep in successful:
        v = reward.values(ep.frames, ep.goal)
        curves.append(v)
        rhos.append(value_order_rho(v))
        mask = np.ones(len(v), bool) if ep.success is None else np.asarray(ep.success, bool)
        if not mask.any():
            raise ValueError(f"Episode {ep.source!r} is listed as successful but has no success frame.")
        first = int(np.argmax(mask))
        if first >= 2:
            rhos_approach.append(value_order_rho(v[: first + 1]))
        success_values.append(v[mask])
    random_values = [reward.values(ep.frames, ep.goal) for ep in random_policy]
    s = np.concatenate(success_values)
    r = np.concatenate(random_values) if random_values else np.array([np.nan])
    pooled = np.concatenate([np.concatenate(curves), r]) if random_values else np.concatenate(curves)
    gap = float(s.mean() - r.mean())
    std = float(np.std(pooled))
    return RewardQuality(
        rho_mean=float(np.nanmean(rhos)), rho_std=float(np.nanstd(rhos)), rho_per_episode=[float(x) for x in rhos],
        gap=gap, gap_z=gap / std if std > 0 else float("nan"),
        success_value_mean=float(s.mean()), random_value_mean=float(r.mean()), success_curves=curves,
        rho_until_success=float(np.mean(rhos_approach)) if rhos_approach else float("nan"),
    )


def plot_value_curves(
    curves: dict[str, np.ndarray],
    path: str | Path,
    success: np.ndarray | None = None,
    title: str = "V(s_t; g) along one held-out episode",
) -> Path:
    """One panel per reward model: V(s_t; g) against t (each model has its own scale); success frames shaded."""
    import matplotlib  # lazy: matplotlib takes ~1 s to import, for plots only; Agg before pyplot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(curves)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 2.8), dpi=90, squeeze=False)
    for ax, (name, v) in zip(axes[0], curves.items()):
        t = np.arange(len(v))
        ax.plot(t, v, lw=1.5)
        if success is not None and np.any(success):
            ax.fill_between(t, v.min(), v.max(), where=np.asarray(success, bool), color="green", alpha=0.12, lw=0)
        ax.set_title(f"{name}\nrho={value_order_rho(v):.2f}", fontsize=9)
        ax.set_xlabel("t (agent step)")
    axes[0][0].set_ylabel("V(s_t; g)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def format_table(rows: dict[str, dict[str, float]], data_source: str) -> str:
    """Markdown table of reward-quality rows (model -> {rho, rho_std, gap, gap_z})."""
    lines = [
        "| reward model | data | rho (mean ± std) | rho until first success | gap | gap / std(V) |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {data_source} | {r['rho']:.3f} ± {r['rho_std']:.3f} | {r.get('rho_until_success', float('nan')):.3f} "
            f"| {r['gap']:.4g} | {r['gap_z']:.2f} |"
        )
    return "\n".join(lines)

"""Learning-curve figures (eval success vs agent steps and wall clock, one line per run; seed groups with 95 % CIs,
lerobot_gcvrl/stats.py) and the figure helpers the sweep's gathering shares (pyplot, style_success_axis,
save_figure)."""

from __future__ import annotations

from pathlib import Path

from lerobot_gcvrl.online.csv_log import read_csv
from lerobot_gcvrl.stats import mean_ci95


def pyplot():
    """matplotlib's pyplot on the Agg backend (headless; imported only when a figure is drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def style_success_axis(ax) -> None:
    """The y axis every success figure shares: eval success in %, 0-100 with a margin, light grid."""
    ax.set_ylabel("eval success (%)")
    ax.set_ylim(-5, 105)
    ax.grid(alpha=0.3)


def save_figure(fig, out_png: Path) -> Path:
    """Lay out, write to a temp file and rename into place (a reader never sees half a PNG); closes the figure."""
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_png.with_name(f".{out_png.stem}.tmp.png")
    fig.tight_layout()
    fig.savefig(tmp, dpi=110)
    pyplot().close(fig)
    tmp.replace(out_png)
    return out_png


def plot_learning_curves(runs: dict[str, Path], out_png: Path, title: str = "", bc_reference: float | None = None):
    """runs: label -> eval_log.csv. Writes a PNG with success vs agent steps and vs wall clock, plus (when the logs
    have it) the simulator's dense return, an analysis-only measure of partial progress that is never trained on."""
    logs = {label: read_csv(Path(p)) for label, p in runs.items()}
    logs = {k: v for k, v in logs.items() if v}
    has_dense = any(r.get("avg_dense_return") not in (None, "") for rows in logs.values() for r in rows)
    fig, axes = pyplot().subplots(1, 3 if has_dense else 2, figsize=(15 if has_dense else 10, 3.6))
    ax_steps, ax_time = axes[0], axes[1]
    for label, rows in logs.items():
        steps = [int(r["step"]) for r in rows]
        success = [100 * float(r["success_rate"]) for r in rows]
        wall = [float(r["wall_s"]) / 60 for r in rows]
        (line,) = ax_steps.plot(steps, success, marker="o", ms=3, label=label)
        ax_time.plot(wall, success, marker="o", ms=3, label=label, color=line.get_color())
        if has_dense:
            dense = [(int(r["step"]), float(r["avg_dense_return"])) for r in rows
                     if r.get("avg_dense_return") not in (None, "")]
            if dense:
                axes[2].plot(*zip(*dense), marker="o", ms=3, label=label, color=line.get_color())
    if bc_reference is not None:
        for ax in (ax_steps, ax_time):
            ax.axhline(100 * bc_reference, color="gray", ls="--", lw=1, label="BC-only policy")
    ax_steps.set_xlabel("agent steps")
    ax_time.set_xlabel("wall clock (min)")
    for ax in (ax_steps, ax_time):
        style_success_axis(ax)
    if has_dense:
        axes[2].set_xlabel("agent steps")
        axes[2].set_ylabel("simulator dense return (analysis only)")
        axes[2].grid(alpha=0.3)
    ax_steps.legend(fontsize=8)
    fig.suptitle(title)
    return save_figure(fig, out_png)


def plot_seed_groups(groups: dict[str, list[Path]], out_png: Path, title: str = "") -> Path:
    """Fig. 3 style: per configuration, mean eval success over seeds with a shaded 95 % confidence interval."""
    fig, ax = pyplot().subplots(figsize=(5.5, 3.6))
    for label, paths in groups.items():
        curves = [{int(r["step"]): 100 * float(r["success_rate"]) for r in read_csv(Path(p))} for p in paths]
        steps, mean, half = mean_ci95(curves)
        ax.plot(steps, mean, label=f"{label} (n={len(curves)})")
        ax.fill_between(steps, [m - h for m, h in zip(mean, half)], [m + h for m, h in zip(mean, half)], alpha=0.2)
    ax.set_xlabel("agent steps")
    style_success_axis(ax)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return save_figure(fig, out_png)

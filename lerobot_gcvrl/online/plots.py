"""Learning-curve figure: eval success rate vs agent steps (and wall clock), one line per run."""

from __future__ import annotations

import csv
from pathlib import Path


def read_csv(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def plot_learning_curves(runs: dict[str, Path], out_png: Path, title: str = "", bc_reference: float | None = None):
    """runs: label -> eval_log.csv. Writes a PNG with success vs agent steps (left) and vs wall-clock (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_steps, ax_time) = plt.subplots(1, 2, figsize=(10, 3.6))
    for label, csv_path in runs.items():
        rows = read_csv(Path(csv_path))
        if not rows:
            continue
        steps = [int(r["step"]) for r in rows]
        success = [100 * float(r["success_rate"]) for r in rows]
        wall = [float(r["wall_s"]) / 60 for r in rows]
        ax_steps.plot(steps, success, marker="o", label=label)
        ax_time.plot(wall, success, marker="o", label=label)
    if bc_reference is not None:
        for ax in (ax_steps, ax_time):
            ax.axhline(100 * bc_reference, color="gray", ls="--", lw=1, label="BC-only policy")
    ax_steps.set_xlabel("agent steps")
    ax_time.set_xlabel("wall clock (min)")
    for ax in (ax_steps, ax_time):
        ax.set_ylabel("eval success (%)")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    ax_steps.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_png.with_name(f".{out_png.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out_png)
    return out_png

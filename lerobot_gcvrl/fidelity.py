"""The learner's fidelity check: our TD-MPC on DMControl from state against TD-MPC's published per-seed curves.

Runs of `configs/dmc/<task>.json` (lerobot-gcvrl-train) log eval returns per agent step; here they become
`<out>/<task>/seed_<n>.csv` (env_step, return; env steps = agent steps x the run's action repeat), then one figure
(ours vs theirs per task: mean and per-seed range) and one table at the published env steps, judged against the
done-when bar: our mean >= 90 % of the published 5-seed mean at the judged points.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

JUDGED = {"cartpole-swingup": (60_000, 100_000), "reacher-easy": (40_000,)}  # env steps the bar applies to
BAR = 0.9  # fraction of the published mean
POINTS = (20_000, 40_000, 60_000, 100_000)


@dataclass
class Curves:
    """Per-seed returns at env steps: {seed: {env_step: return}}."""

    seeds: dict[int, dict[int, float]]

    def at(self, env_step: int) -> list[float]:
        return [c[env_step] for c in self.seeds.values() if env_step in c]

    def steps(self) -> list[int]:
        return sorted({s for c in self.seeds.values() for s in c})


def read_reference(path: Path) -> Curves:
    seeds: dict[int, dict[int, float]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            seeds.setdefault(int(row["seed"]), {})[int(row["env_step"])] = float(row["return"])
    return Curves(seeds)


def run_curve(run_dir: Path) -> dict[int, float]:
    """{env_step: eval return} of one run (its eval_log.csv; action repeat from its train_config.json)."""
    cfg_file = next(iter(sorted(run_dir.glob("checkpoints/*/pretrained_model/train_config.json"))), None)
    if cfg_file is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoint with a train_config.json yet.")
    repeat = int(json.loads(cfg_file.read_text())["env"]["action_repeat"])
    with open(run_dir / "eval_log.csv", newline="") as f:
        return {int(r["step"]) * repeat: float(r["avg_return"]) for r in csv.DictReader(f)}


def gather(runs: Path, out: Path) -> dict[str, Curves]:
    """<runs>/<task>/seed_<n>/ -> <out>/<task>/seed_<n>.csv; returns our curves per task."""
    ours: dict[str, Curves] = {}
    for task_dir in sorted(p for p in runs.iterdir() if p.is_dir()):
        seeds = {}
        for run in sorted(task_dir.glob("seed_*")):
            if not run.name.removeprefix("seed_").isdigit() or not (run / "eval_log.csv").exists():
                continue
            seed = int(run.name.removeprefix("seed_"))
            seeds[seed] = run_curve(run)
            dest = out / task_dir.name / f"seed_{seed}.csv"
            dest.parent.mkdir(parents=True, exist_ok=True)
            with open(dest, "w", newline="") as f:
                writer = csv.writer(f)
                writer.writerow(["env_step", "return"])
                writer.writerows((s, round(r, 1)) for s, r in sorted(seeds[seed].items()))
        if seeds:
            ours[task_dir.name] = Curves(seeds)
    return ours


def read_gathered(out: Path, task: str) -> Curves:
    seeds = {}
    for f in sorted((out / task).glob("seed_*.csv")):
        with open(f, newline="") as fh:
            seeds[int(f.stem.removeprefix("seed_"))] = {int(r["env_step"]): float(r["return"])
                                                       for r in csv.DictReader(fh)}
    return Curves(seeds)


def _cell(values: list[float]) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.0f} (n=1)"
    return f"{np.mean(values):.0f} ({min(values):.0f}-{max(values):.0f}, n={len(values)})"


def table(ours: dict[str, Curves], refs: dict[str, Curves]) -> str:
    """Markdown: per task, ours and TD-MPC's mean (range, n) at POINTS, and the verdict at the judged points."""
    lines = ["| task | curve | " + " | ".join(f"{p // 1000}K" for p in POINTS) + " |",
             "|---|---|" + "---|" * len(POINTS)]
    verdicts = []
    for task, ref in refs.items():
        mine = ours.get(task, Curves({}))
        lines.append(f"| {task} | ours | " + " | ".join(_cell(mine.at(p)) for p in POINTS) + " |")
        lines.append(f"| {task} | TD-MPC | " + " | ".join(_cell(ref.at(p)) for p in POINTS) + " |")
        for p in JUDGED.get(task, ()):
            have, want = mine.at(p), BAR * float(np.mean(ref.at(p)))
            if not have:
                verdicts.append(f"- {task} at {p // 1000}K: not reached yet (bar {want:.0f})")
                continue
            ok = np.mean(have) >= want
            verdicts.append(f"- {task} at {p // 1000}K: ours {np.mean(have):.0f} (n={len(have)}) vs bar {want:.0f} "
                            f"(90 % of TD-MPC's {np.mean(ref.at(p)):.0f}): {'met' if ok else 'NOT met'}")
    return "\n".join(lines + [""] + verdicts)


def plot(ours: dict[str, Curves], refs: dict[str, Curves], path: Path, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(refs), figsize=(5.5 * len(refs), 4), squeeze=False)
    for ax, (task, ref) in zip(axes[0], refs.items()):
        for curves, label, color in ((ref, "TD-MPC (published, 5 seeds)", "tab:gray"),
                                     (ours.get(task, Curves({})), "ours", "tab:blue")):
            steps = [s for s in curves.steps() if curves.at(s)]
            if not steps:
                continue
            vals = [curves.at(s) for s in steps]
            x = np.asarray(steps) / 1000
            n = len(curves.seeds)
            ax.plot(x, [np.mean(v) for v in vals], color=color, marker="o", ms=3,
                    label=label if curves is ref else f"{label} ({n} seed{'s' if n != 1 else ''})")
            ax.fill_between(x, [min(v) for v in vals], [max(v) for v in vals], color=color, alpha=0.2)
        for p in JUDGED.get(task, ()):
            ax.plot([p / 1000], [BAR * np.mean(ref.at(p))], marker="_", ms=18, color="tab:red")
        ax.set(title=task, xlabel="env steps (K)", ylabel="episode return", ylim=(0, 1000), xlim=(0, None))
        ax.legend(loc="lower right", fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(title or "mean and per-seed range; red: the 90 % bar", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)

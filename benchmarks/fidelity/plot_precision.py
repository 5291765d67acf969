"""Does bf16 cost learning? cartpole-swingup curves gathered by `lerobot-gcvrl-fidelity` in several folders (fp32,
bf16 autocast, bf16 with R's and Q's outputs in bf16), drawn on one axis with TD-MPC's published curve, and a table
of each arm's mean (per-seed values) at the env steps both have.

    .venv/bin/python benchmarks/fidelity/plot_precision.py --task cartpole-swingup \\
        --arm "fp32=results/fidelity" --arm "bf16=results/fidelity/bf16_learning/fixed" \\
        --out results/fidelity/bf16_learning/cartpole-swingup.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from lerobot_gcvrl.fidelity import Curves, read_gathered, read_reference

REFERENCE = Path(__file__).resolve().parents[2] / "results" / "fidelity" / "reference"
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="cartpole-swingup")
    p.add_argument("--arm", action="append", required=True, help="NAME=FOLDER (a lerobot-gcvrl-fidelity --out)")
    p.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    return p.parse_args()


def arm_table(arms: dict[str, Curves]) -> str:
    steps = sorted(set.intersection(*(set(c.steps()) for c in arms.values())))
    lines = ["| env steps | " + " | ".join(arms) + " |", "|---|" + "---|" * len(arms)]
    for s in steps:
        cells = [f"{np.mean(c.at(s)):.0f} ({', '.join(f'{v:.0f}' for v in c.at(s))})" for c in arms.values()]
        lines.append(f"| {s // 1000}K | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(task: str, arms: dict[str, Curves], ref: Curves, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for (name, curves), color in zip([("TD-MPC (published, 5 seeds)", ref), *arms.items()], ("tab:gray", *COLORS)):
        steps = [s for s in curves.steps() if curves.at(s)]
        vals = [curves.at(s) for s in steps]
        x = np.asarray(steps) / 1000
        n = len(curves.seeds)
        label = name if curves is ref else f"{name} ({n} seed{'s' if n != 1 else ''})"
        ax.plot(x, [np.mean(v) for v in vals], color=color, marker="o", ms=3, label=label)
        ax.fill_between(x, [min(v) for v in vals], [max(v) for v in vals], color=color, alpha=0.15)
    ax.set(title=f"{task}: mean and per-seed range", xlabel="env steps (K)", ylabel="episode return",
           ylim=(0, 1000), xlim=(0, None))
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    args = parse_args()
    arms = {}
    for spec in args.arm:
        name, sep, folder = spec.partition("=")
        if not sep or not (Path(folder) / args.task).is_dir():
            raise SystemExit(f"--arm {spec!r}: want NAME=FOLDER with FOLDER/{args.task}/seed_<n>.csv")
        arms[name] = read_gathered(Path(folder), args.task)
    plot(args.task, arms, read_reference(REFERENCE / f"tdmpc_{args.task}.csv"), args.out)
    print(arm_table(arms))
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()

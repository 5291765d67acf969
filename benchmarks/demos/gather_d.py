"""Gather the demo-set comparison's configuration (d) runs on MoDem's demos (benchmarks/demos/run_d.sh) beside the
20K grid's (d) cells on our expert's demos (results/fig3), into results/demos.

    python benchmarks/demos/gather_d.py --runs /root/demos/runs/d_modem --grid results/fig3 --out results/demos

Writes d_modem/<task>/d_balanced/seed_<n>.csv (+ .json: finished or not, the BC eval) in the sweep's gathered layout,
d_balanced.md (per task and demo set: after BC, success at the end pooled over the last 10 % of the budget as the
Fig. 3 table pools it, AUC, dense return at the end, each seed's end) and d_balanced.png (success and dense return
per task, each demo set's mean over seeds with each seed thin). Same config, same eval seeds on both sides.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from lerobot_gcvrl.online.csv_log import write_csv
from lerobot_gcvrl.online.plots import pyplot, save_figure, style_success_axis
from lerobot_gcvrl.sweep.gather import (EVAL_COLUMNS, EVAL_SLACK, WINDOW_FRACTION, Curve, _fmt, cell_stats,
                                        load_results, window_mean)

BUDGET = 20_000
CONFIG = "d_balanced"
SETS = {"shipped": "our expert's", "modem": "MoDem's"}  # ours: the 20K grid's cells (results/fig3)


def gather_runs(runs: Path, out: Path) -> list[Path]:
    """Copy each run's online evals (up to the budget) and its state into out/d_modem/<task>/d_balanced/."""
    written = []
    for log in sorted(Path(runs).glob("*/seed_*/eval_log.csv")):
        task, seed = log.parent.parent.name, log.parent.name
        with open(log, newline="") as f:
            rows = list(csv.DictReader(f))
        bc = next((float(r["success_rate"]) for r in rows if r["phase"] == "bc"), None)
        steps = [r for r in rows if r["phase"] == "step" and int(float(r["step"])) <= BUDGET + EVAL_SLACK]
        if not steps:
            continue
        dest = out / "d_modem" / task / CONFIG / f"{seed}.csv"
        dest.parent.mkdir(parents=True, exist_ok=True)
        write_csv(dest, steps, EVAL_COLUMNS)
        done = int(float(steps[-1]["step"])) + EVAL_SLACK >= BUDGET
        dest.with_suffix(".json").write_text(json.dumps(
            {"status": "done" if done else "running", "bc_success": bc, "source": str(log.parent),
             "gathered": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, indent=2) + "\n")
        written.append(dest)
    return written


def sides(grid: Path, out: Path) -> dict[tuple[str, str], list[Curve]]:
    """(task, demo set) -> curves, for the tasks MoDem's (d) ran on."""
    modem = {t: c for (t, cfg), c in load_results(out / "d_modem").items() if cfg == CONFIG}
    shipped = {t: c for (t, cfg), c in load_results(grid).items() if cfg == CONFIG and t in modem}
    return {**{(t, "shipped"): c for t, c in shipped.items()}, **{(t, "modem"): c for t, c in modem.items()}}


def table(res: dict[tuple[str, str], list[Curve]]) -> list[str]:
    lines = ["| task | demo set | finished seeds (running) | after BC (%) | success at end (%) | AUC (%) "
             "| dense return at end | each seed at end (%) |", "|---|---|---|---|---|---|---|---|"]
    width = BUDGET // WINDOW_FRACTION
    for (task, demo_set), curves in sorted(res.items(), key=lambda kv: (kv[0][0], list(SETS).index(kv[0][1]))):
        s = cell_stats(curves, BUDGET)
        running = sum(not c.finished for c in curves)
        ends = ", ".join(f"s{c.seed}: {window_mean(c, BUDGET, width):.0f}" + ("" if c.finished else " (running)")
                         for c in curves)
        if s is None:
            lines.append(f"| {task} | {SETS[demo_set]} | 0 ({running}) | – | – | – | – | {ends} |")
            continue
        bc = "–" if s.bc is None else _fmt(s.bc)
        dense = "–" if s.dense_final is None else _fmt(s.dense_final)
        lines.append(f"| {task} | {SETS[demo_set]} | {s.n} ({running}) | {bc} | {_fmt(s.final)} | {_fmt(s.auc)} "
                     f"| {dense} | {ends} |")
    return lines


def plot(res: dict[tuple[str, str], list[Curve]], out_png: Path) -> Path:
    tasks = sorted({t for t, _ in res})
    plt = pyplot()
    fig, axes = plt.subplots(2, len(tasks), figsize=(5 * len(tasks), 6), squeeze=False, sharex=True)
    for col, task in enumerate(tasks):
        for demo_set, color in (("shipped", "tab:green"), ("modem", "tab:purple")):
            curves = res.get((task, demo_set), [])
            for row, metric in enumerate(("success", "dense")):
                ax = axes[row][col]
                series = [(c.steps, getattr(c, metric)) for c in curves if getattr(c, metric) is not None]
                for xs, ys in series:
                    ax.plot(xs, ys, color=color, lw=0.7, alpha=0.4)
                if series:
                    n = min(len(ys) for _, ys in series)
                    ax.plot(series[0][0][:n], np.mean([ys[:n] for _, ys in series], axis=0), color=color, lw=2,
                            label=f"{SETS[demo_set]} demos (n={len(series)})")
        style_success_axis(axes[0][col])
        axes[0][col].set_title(f"{task}: (d) at 20K agent steps")
        axes[0][col].legend(fontsize=8)
        axes[1][col].set_ylabel("dense return (measured only)")
        axes[1][col].set_xlabel("agent steps")
    fig.tight_layout()
    return save_figure(fig, out_png)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=Path, default=Path("/root/demos/runs/d_modem"))
    p.add_argument("--grid", type=Path, default=Path("results/fig3"))
    p.add_argument("--out", type=Path, default=Path("results/demos"))
    a = p.parse_args()
    print(f"gathered {len(gather_runs(a.runs, a.out))} runs from {a.runs}")
    res = sides(a.grid, a.out)
    md = a.out / "d_balanced.md"
    md.write_text("\n".join(table(res)) + "\n")
    print(md.read_text())
    print(f"figure: {plot(res, a.out / 'd_balanced.png')}")


if __name__ == "__main__":
    main()

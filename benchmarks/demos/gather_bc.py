"""Gather the demo-set comparison's BC-only runs (benchmarks/demos/run_bc.sh) into results/demos.

    python benchmarks/demos/gather_bc.py --runs /root/demos/runs/bc --out results/demos

Writes bc_only.csv (task, demo set, seed, BC steps, held-out successes / episodes, mean dense return, wall time,
machine) and bc_only.md (per task and set: the seeds' rates, pooled rate with its 95 % Wilson interval).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from lerobot_gcvrl.task_table import TASK_TABLE
from lerobot_gcvrl.stats import wilson_interval

FIELDS = ["task", "demo_set", "seed", "bc_steps", "successes", "episodes", "avg_dense_return", "wall_s", "cpu"]


def read_run(run: Path) -> dict | None:
    """One finished BC-only run's row (None while it is unfinished)."""
    summary_file, log = run / "summary.json", run / "eval_log.csv"
    if not summary_file.is_file() or not log.is_file():
        return None
    summary = json.loads(summary_file.read_text())
    row = next(r for r in csv.DictReader(open(log)) if r["phase"] == "bc")
    n = int(row["n_episodes"])
    config = json.loads((run / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text())
    return {"task": run.parents[1].name, "demo_set": run.parent.name, "seed": int(run.name.split("_")[1]),
            # null: the loop's default, 2 x the 5 demos x the episode length
            "bc_steps": config["online"]["bc_steps"] or 2 * 5 * TASK_TABLE[run.parents[1].name].episode_length,
            "successes": round(float(row["success_rate"]) * n), "episodes": n,
            "avg_dense_return": float(row["avg_dense_return"]), "wall_s": summary["wall_s"],
            "cpu": summary["machine"]["cpu"]}


def table(rows: list[dict]) -> str:
    lines = ["| task | demo set | per seed (successes / held-out episodes) | pooled | 95 % Wilson | mean dense return |",
             "|---|---|---|---|---|---|"]
    for task in sorted({r["task"] for r in rows}):
        for demo_set in sorted({r["demo_set"] for r in rows if r["task"] == task}):
            rs = sorted((r for r in rows if r["task"] == task and r["demo_set"] == demo_set), key=lambda r: r["seed"])
            k, n = sum(r["successes"] for r in rs), sum(r["episodes"] for r in rs)
            lo, hi = wilson_interval(k, n)
            per = ", ".join(f"s{r['seed']}: {r['successes']}/{r['episodes']}" for r in rs)
            ret = sum(r["avg_dense_return"] for r in rs) / len(rs)
            lines.append(f"| {task} | {demo_set} | {per} | {k}/{n} = {100 * k / n:.0f} % | "
                         f"{100 * lo:.0f}-{100 * hi:.0f} % | {ret:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=Path, default=Path("/root/demos/runs/bc"))
    p.add_argument("--out", type=Path, default=Path("results/demos"))
    a = p.parse_args(argv)
    rows = [r for run in sorted(a.runs.glob("*/*/seed_*")) if run.is_dir() for r in [read_run(run)] if r]
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "bc_only.csv", "w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        w.writerows(rows)
    (a.out / "bc_only.md").write_text(table(rows))
    print(table(rows))


if __name__ == "__main__":
    main()

"""Fig. 3 from runs: mean eval success over seeds with 95 % confidence intervals, one line per configuration.

    python -m lerobot_gcvrl.scripts.plot_results --group "(a) sparse=outputs/door_a_s*" \
        --group "(d) balanced=outputs/door_d_s*" --out results/door_fig3.png --title door
Each glob matches run folders of lerobot-gcvrl-train (their eval_log.csv is read) or eval-log CSV files, e.g. the
gathered `results/fig3/door/d_balanced/seed_*.csv`.
"""

import argparse
import glob
from pathlib import Path

from lerobot_gcvrl.online.plots import plot_seed_groups


def _eval_log(path: Path) -> Path | None:
    """A run folder's eval_log.csv, or the path itself when it is a CSV file (a gathered seed_<n>.csv)."""
    if path.is_file():
        return path if path.suffix == ".csv" else None
    log = path / "eval_log.csv"
    return log if log.is_file() else None


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--group", action="append", required=True, help="LABEL=GLOB of run folders (repeatable)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--title", default="")
    args = p.parse_args(argv)
    groups = {}
    for spec in args.group:
        if "=" not in spec:
            raise SystemExit(f"--group must be LABEL=GLOB, got {spec!r}")
        label, pattern = spec.split("=", 1)
        runs = [_eval_log(Path(r)) for r in sorted(glob.glob(pattern))]
        runs = [r for r in runs if r is not None]
        if not runs:
            raise SystemExit(f"No run folder with an eval_log.csv and no .csv file matches {pattern!r}.")
        groups[label] = runs
    print(plot_seed_groups(groups, args.out, args.title))


if __name__ == "__main__":
    main()

"""Fig. 3 from runs: mean eval success over seeds with 95 % confidence intervals, one line per configuration.

    python -m lerobot_gcvrl.scripts.plot_results --group "(a) sparse=outputs/door_a_s*" \
        --group "(d) balanced=outputs/door_d_s*" --out results/door_fig3.png --title door
Each glob matches run folders of lerobot-gcvrl-train (their eval_log.csv is read).
"""

import argparse
import glob
from pathlib import Path

from lerobot_gcvrl.online.plots import plot_seed_groups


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
        runs = [Path(r) / "eval_log.csv" for r in sorted(glob.glob(pattern)) if (Path(r) / "eval_log.csv").is_file()]
        if not runs:
            raise SystemExit(f"No run with an eval_log.csv matches {pattern!r}.")
        groups[label] = runs
    print(plot_seed_groups(groups, args.out, args.title))


if __name__ == "__main__":
    main()

"""`lerobot-gcvrl-fidelity`: DMControl fidelity runs against TD-MPC's published curves (lerobot_gcvrl/fidelity.py).

    lerobot-gcvrl-fidelity --runs /root/fidelity/runs/asis --out results/fidelity

Reads <runs>/<task>/seed_<n>/ (lerobot-gcvrl-train output dirs of configs/dmc/<task>.json), writes
<out>/<task>/seed_<n>.csv, <out>/fidelity.png and prints the table (ours vs TD-MPC at 20K/40K/60K/100K env steps and
the 90 % verdicts); --table-to writes it to a file too.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_gcvrl.fidelity import gather, plot, read_gathered, read_reference, table

REFERENCE = Path(__file__).resolve().parents[2] / "results" / "fidelity" / "reference"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=Path, help="folder of <task>/seed_<n> runs (omit: redraw from --out's CSVs)")
    ap.add_argument("--out", type=Path, default=Path("results/fidelity"))
    ap.add_argument("--reference", type=Path, default=REFERENCE, help="folder of tdmpc_<task>.csv")
    ap.add_argument("--title", default="")
    ap.add_argument("--table-to", type=Path)
    args = ap.parse_args(argv)
    refs = {f.stem.removeprefix("tdmpc_"): read_reference(f) for f in sorted(args.reference.glob("tdmpc_*.csv"))}
    if not refs:
        ap.error(f"no tdmpc_<task>.csv in {args.reference}")
    if args.runs is not None:
        if not args.runs.is_dir():
            ap.error(f"--runs {args.runs} is not a folder")
        gather(args.runs, args.out)
    ours = {task: read_gathered(args.out, task) for task in refs}
    plot(ours, refs, args.out / "fidelity.png", args.title)
    text = table(ours, refs)
    print(text)
    if args.table_to:
        args.table_to.write_text(text + "\n")
    print(f"figure: {args.out / 'fidelity.png'}")


if __name__ == "__main__":
    main()

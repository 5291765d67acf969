"""Convert MoDem (.pt) or Minari D4RL (hdf5) Adroit demos into our LeRobotDataset layout, re-rendering each frame.

MoDem files are loaded without running any code they contain (numeric numpy arrays only) and their alignment is
verified against their own observations (see lerobot_gcvrl.demos.importers).

    lerobot-gcvrl-import-demos --format modem --task door --source demonstrations/door --root outputs/modem_door
    lerobot-gcvrl-import-demos --format minari --task pen --source main_data.hdf5 --root outputs/minari_pen \
        --max-episodes 5
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from lerobot_gcvrl.demos.importers import ImportConfig, import_demos
from lerobot_gcvrl.task_table import TASK_TABLE
from lerobot_gcvrl.cli import run_cli


def parse_args(argv: list[str] | None = None) -> ImportConfig:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--format", choices=["modem", "minari"], required=True)
    p.add_argument("--task", choices=list(TASK_TABLE), required=True)
    p.add_argument("--source", type=Path, required=True, help="modem: folder of .pt files; minari: the hdf5 file")
    p.add_argument("--root", type=Path, required=True, help="output dataset folder")
    p.add_argument("--repo-id", default=None)
    p.add_argument("--image-size", type=int, default=224)
    p.add_argument("--camera", default="view_1")
    p.add_argument("--success-threshold", choices=["modem", "gymnasium"], default="modem")
    p.add_argument("--max-episodes", type=int, default=None)
    p.add_argument("--frame-step", type=int, default=2, help="minari: env steps per agent step (action repeat)")
    p.add_argument("--modem-alignment", choices=["check", "warn"], default="check",
                   help="modem: refuse files whose re-simulation does not reproduce their own record (check), or "
                        "import them anyway with a warning (warn)")
    p.add_argument("--modem-median-tolerance", type=float, default=1e-2,
                   help="modem: largest allowed median (over agent steps) position error, rad / m (measured on "
                        "MoDem's files: 1.1-4.5e-3)")
    p.add_argument("--modem-object-tolerance", type=float, default=2e-2,
                   help="modem: largest allowed object-state error at the first recorded success and at the end "
                        "(measured: <= 4.2e-3)")
    p.add_argument("--modem-success-steps", type=int, default=2,
                   help="modem: agent steps whose re-simulated success may differ from the recorded one "
                        "(measured: <= 1)")
    p.add_argument("--vcodec", default="libsvtav1")
    a = p.parse_args(argv)
    return ImportConfig(**vars(a))


def main(argv: list[str] | None = None) -> None:
    # force: importing lerobot has configured the root logger already, and basicConfig would be a no-op
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s", force=True)
    cfg = parse_args(argv)
    run_cli("lerobot-gcvrl-import-demos", lambda: print(f"Dataset written to {import_demos(cfg)}"))


if __name__ == "__main__":
    main()

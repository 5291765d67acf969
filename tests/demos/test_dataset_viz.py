"""The shipped demos open in LeRobot's own viewer (lerobot-dataset-viz, saving a .rrd file instead of a window)."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "datasets" / "gcvrl_adroit_door"


def test_door_demo_opens_in_lerobot_dataset_viz(tmp_path):
    viz = Path(sys.executable).parent / "lerobot-dataset-viz"
    r = subprocess.run([str(viz), "--repo-id", "lerobot_gcvrl/gcvrl_adroit_door", "--root", str(ROOT),
                        "--episode-index", "0", "--save", "1", "--output-dir", str(tmp_path), "--num-workers", "0"],
                       capture_output=True, text=True, timeout=600, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    rrd = list(tmp_path.glob("*.rrd"))
    assert rrd and rrd[0].stat().st_size > 10_000

"""The one table of Fig. 3 configurations (lerobot_gcvrl/configurations.py): configs/make_configs.py writes the
committed config files from it byte for byte, and the sweep and the policy cards read their names from it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from lerobot_gcvrl.configurations import CONFIGURATIONS, FIG3, recognise

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_make_configs_writes_the_committed_files(tmp_path):
    shutil.copy(CONFIGS / "make_configs.py", tmp_path)
    subprocess.run([sys.executable, str(tmp_path / "make_configs.py")], check=True)
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.glob("*/*.json"))
    assert written == sorted(p.relative_to(CONFIGS) for p in CONFIGS.glob("*/*.json"))  # every file, no other
    assert all((tmp_path / p).read_bytes() == (CONFIGS / p).read_bytes() for p in written)


def test_sweep_and_cards_read_the_table():
    from lerobot_gcvrl.sweep.grid import ALL_CONFIGS, CONFIGS as GRID_CONFIGS, LABELS

    assert GRID_CONFIGS == tuple(FIG3) and ALL_CONFIGS == tuple(CONFIGURATIONS)
    assert LABELS == {name: c.label for name, c in CONFIGURATIONS.items()}
    for config in FIG3.values():
        assert recognise({**config.flags, "agent_steps": 100}) is config
    assert recognise({**FIG3["d_balanced"].flags, "demo_schedule": "constant"}) is None

"""MoDem's real demonstration files (tests/data/modem_demos, MIT) import by default, labelled with their own
recorded success, and a tolerance tighter than what they need refuses them with one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lerobot_gcvrl  # noqa: F401  (GL backend before mujoco)
from lerobot_gcvrl.demos.importers import ImportConfig, import_demos, load_modem_file
from lerobot_gcvrl.errors import ModemAlignmentError

DATA = Path(__file__).resolve().parents[1] / "data" / "modem_demos"
FILES = {"door": DATA / "adroit-door" / "0.pt", "hammer": DATA / "adroit-hammer" / "2.pt",
         "pen": DATA / "adroit-pen" / "2.pt"}
SIZE = 32


def _import(tmp_path, task, **kw):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = import_demos(ImportConfig(format="modem", source=FILES[task], task=task, root=tmp_path / "ds",
                                     image_size=SIZE, repo_id="tester/modem", **kw))
    return LeRobotDataset("tester/modem", root=root, video_backend="pyav"), root


@pytest.mark.parametrize("task", ["door", "hammer", "pen"])
def test_real_modem_file_imports_by_default_with_its_recorded_success(tmp_path, task):
    import json

    demo = load_modem_file(FILES[task])
    recorded = np.array([bool(i["goal_achieved"]) for i in demo["infos"]])
    ds, root = _import(tmp_path, task)
    table = ds.hf_dataset.with_format("numpy")
    assert len(ds) == len(demo["actions"])
    np.testing.assert_array_equal(np.asarray(table["next.success"]).reshape(-1), recorded)
    np.testing.assert_allclose(np.asarray(table["next.reward"]).reshape(-1), recorded.astype(np.float32) - 1.0)
    np.testing.assert_allclose(np.stack(table["action"]), np.asarray(demo["actions"], np.float32), atol=1e-7)
    meta = json.loads((root / "meta" / "gcvrl_demos.json").read_text())
    check = meta["episodes"][0]["modem_check"]
    assert meta["license"] == "mit" and meta["modem_checks"]["object_state"] == 2e-2
    assert check["position_error_median"] < 5e-3 and check["object_error_end"] < 1e-2
    # hammer 2 and pen 2: one agent step at a success threshold, where re-simulation and record disagree
    assert check["success_steps_differing"] == (0 if task == "door" else 1)
    assert meta["episodes"][0]["first_success"] == int(np.argmax(recorded)) + 1


def test_tighter_success_tolerance_refuses_the_file_and_writes_nothing(tmp_path):
    with pytest.raises(ModemAlignmentError, match=r"success flags differ at 1 agent step.*--modem-alignment warn"):
        _import(tmp_path, "pen", modem_success_steps=0)
    assert not (tmp_path / "ds").exists()


def test_import_cli_refusal_is_one_line(tmp_path):
    out = subprocess.run([sys.executable, "-m", "lerobot_gcvrl.scripts.import_demos", "--format", "modem", "--task",
                          "hammer", "--source", str(FILES["hammer"]), "--root", str(tmp_path / "ds"),
                          "--image-size", str(SIZE), "--modem-object-tolerance", "1e-7"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 1
    errors = [line for line in out.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "object state error" in errors[0] and "Traceback" not in out.stderr
    assert not (tmp_path / "ds").exists()


def test_plain_pickle_of_plain_data_loads_and_one_with_code_is_refused(tmp_path):
    import pickle

    from lerobot_gcvrl.errors import UnsafeDemoFileError

    good, bad = tmp_path / "good.pt", tmp_path / "bad.pt"
    good.write_bytes(pickle.dumps({"actions": np.zeros((2, 3), np.float32), "infos": [{"a": 1}] * 2}, protocol=4))
    bad.write_bytes(pickle.dumps({"actions": [1.0], "infos": [], "f": print}, protocol=4))
    assert load_modem_file(good)["actions"].shape == (2, 3)
    with pytest.raises(UnsafeDemoFileError, match=r"Refused to load .*builtins\.print"):
        load_modem_file(bad)

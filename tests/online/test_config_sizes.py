"""Bad sizes of lerobot-gcvrl-train are refused before anything runs (issue: reliability, bad sizes)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import lerobot_gcvrl  # noqa: F401
from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig
from lerobot_gcvrl.online.configuration import GCVRLTrainConfig, OnlineConfig
from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig


def config(tmp_path, batch_size=8, **online):
    online = {"bc_pretrain": False, "use_vip_reward": False, "demo_schedule": "none", **online}
    return GCVRLTrainConfig(env=GCVRLAdroitEnvConfig(task="door"), policy=GCVRLTDMPCConfig(push_to_hub=False),
                            online=OnlineConfig(**online), batch_size=batch_size, output_dir=tmp_path / "run")


@pytest.mark.parametrize("batch_size, online, message", [
    (0, {}, "batch_size must be >= 1, got 0"),
    (-1, {}, "batch_size must be >= 1, got -1"),
    (8, {"bc_steps": -1, "bc_pretrain": True}, "online.bc_steps must be >= 1"),
    (8, {"buffer_capacity": 10}, "online.buffer_capacity=10 cannot hold one episode of 100 agent steps"),
])
def test_bad_sizes_are_refused_by_validate(tmp_path, batch_size, online, message):
    cfg = config(tmp_path, batch_size, **online)
    if online.get("bc_pretrain"):
        from lerobot.configs.default import DatasetConfig

        cfg.dataset = DatasetConfig(repo_id="local/x", root=str(tmp_path / "ds"))
    with pytest.raises(ValueError, match=message):
        cfg.validate()
    assert not (tmp_path / "run").exists()


def test_the_cli_refuses_a_zero_batch_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run([sys.executable, "-m", "lerobot_gcvrl.scripts.train",
                           "--config_path=configs/dmc/cartpole-swingup.json", f"--output_dir={out}", "--batch_size=0"],
                          capture_output=True, text=True, timeout=300, env=env,
                          cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    assert proc.returncode != 0
    assert "batch_size must be >= 1, got 0" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()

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


def _dmc_cfg(out, resume=False):
    from lerobot_gcvrl.envs.configs import DMCEnvConfig

    online = OnlineConfig(bc_pretrain=False, use_vip_reward=False, demo_schedule="none")
    return GCVRLTrainConfig(env=DMCEnvConfig(task="cartpole-swingup"), policy=GCVRLTDMPCConfig(push_to_hub=False),
                            online=online, output_dir=out, resume=resume)


def test_an_empty_output_dir_that_is_a_symlink_is_used_as_it_is(tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir()
    link = tmp_path / "run"
    link.symlink_to(target)
    cfg = _dmc_cfg(link)
    cfg.validate()
    assert cfg.output_dir == link and link.is_symlink() and target.is_dir()


def test_a_folder_without_checkpoints_is_reused_its_files_set_aside(tmp_path, capsys):
    from lerobot_gcvrl.online.loop import set_aside_files_of_unfinished_start

    out = tmp_path / "run"
    out.mkdir()
    (out / "train_log.csv").write_text("step\n1\n")
    cfg = _dmc_cfg(out)
    cfg.validate()  # LeRobot's FileExistsError is not raised for it
    set_aside_files_of_unfinished_start(out)
    aside = [p for p in out.iterdir()]
    assert len(aside) == 1 and aside[0].name.startswith("unfinished-")
    assert (aside[0] / "train_log.csv").read_text() == "step\n1\n"  # nothing lost
    assert "has no checkpoint" in capsys.readouterr().out


def test_a_folder_with_checkpoints_is_refused_with_the_resume_command(tmp_path):
    from lerobot_gcvrl.errors import GCVRLInputError

    out = tmp_path / "run"
    (out / "checkpoints" / "000100").mkdir(parents=True)
    with pytest.raises(GCVRLInputError, match="holds a run with checkpoints: resume it with --config_path"):
        _dmc_cfg(out).validate()

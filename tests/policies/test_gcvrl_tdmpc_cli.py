"""Smoke runs of the REAL lerobot-train and lerobot-eval CLIs on a tiny dataset (no plugin flag needed)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tests.policies.conftest import make_tiny_dataset

BIN = Path(sys.executable).parent
ENV_ARGS = ["--env.type=gcvrl_adroit", "--env.task=door", "--env.image_size=32", "--env.episode_length=5"]


def _run(cmd, log: Path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    log.write_text(proc.stdout + proc.stderr)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]


def test_lerobot_train_then_eval(tmp_path):
    root = make_tiny_dataset(tmp_path / "ds", n_episodes=2, n_frames=12)
    out = tmp_path / "train"
    _run(
        [
            str(BIN / "lerobot-train"),
            "--policy.type=gcvrl_tdmpc",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--policy.bc_coef=1.0",
            "--dataset.repo_id=local/tiny",
            f"--dataset.root={root}",
            *ENV_ARGS,
            "--steps=4",
            "--batch_size=4",
            "--num_workers=0",
            "--env_eval_freq=4",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            f"--output_dir={out}",
        ],
        tmp_path / "train.log",
    )
    ckpt = out / "checkpoints" / "000004" / "pretrained_model"
    for name in (
        "config.json",
        "model.safetensors",
        "train_config.json",
        "policy_preprocessor.json",
        "policy_postprocessor.json",
    ):
        assert (ckpt / name).exists(), name
    assert json.loads((ckpt / "config.json").read_text())["type"] == "gcvrl_tdmpc"
    assert list((out / "eval").rglob("*.mp4"))

    eval_out = tmp_path / "eval"
    _run(
        [
            str(BIN / "lerobot-eval"),
            f"--policy.path={ckpt}",
            *ENV_ARGS,
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            f"--output_dir={eval_out}",
        ],
        tmp_path / "eval.log",
    )
    info = json.loads((eval_out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert list((eval_out / "videos").rglob("*.mp4"))

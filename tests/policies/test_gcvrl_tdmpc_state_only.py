"""gcvrl_tdmpc without a camera (TD-MPC's state modality) on a real DMControl task: the encoder, a few updates through
the real lerobot-gcvrl-train loop (configuration (a) on the env's reward, no dataset), resume, save/load and
LeRobot's lerobot-eval on the checkpoint."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import lerobot_gcvrl  # noqa: F401
from lerobot_gcvrl.envs.configs import DMCEnvConfig
from lerobot_gcvrl.features import GOAL_KEY, STATE_KEY
from lerobot_gcvrl.online.buffer import Prioritized, SequenceBuffer
from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec

pytest.importorskip("dm_control", reason="dm-control is the optional `dmc` extra (make setup installs it)")

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[2]
TINY = ["--policy.mlp_dim=32", "--policy.enc_dim=16", "--policy.latent_dim=8", "--policy.num_samples=16",
        "--policy.num_elites=4", "--policy.num_pi_trajs=2", "--policy.iterations=2", "--batch_size=16",
        "--online.seed_steps=125", "--online.eval_freq=125", "--online.eval_episodes=2", "--online.eval_videos=1",
        "--online.save_freq=125"]


def _run(cmd, timeout=600):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    return proc


def _policy(**kwargs):
    from lerobot.policies import make_policy

    cfg = GCVRLTDMPCConfig(device="cpu", push_to_hub=False, frame_stack=1, **kwargs)
    return make_policy(cfg, env_cfg=DMCEnvConfig(task="cartpole-swingup"))


def test_state_encoder_is_tdmpcs_mlp():
    policy = _policy()
    enc = policy.model.encoder
    assert not hasattr(enc, "convs")
    layers = list(enc.state_enc)
    assert [type(m).__name__ for m in layers] == ["Linear", "ELU", "Linear"]
    assert (layers[0].in_features, layers[0].out_features, layers[2].out_features) == (5, 256, 50)
    z = policy.model.encode(None, torch.zeros(3, 5))
    assert z.shape == (3, 50)


def test_state_only_refuses_frame_stacks():
    with pytest.raises(ValueError, match="frame_stack=1"):
        _policy_cfg = GCVRLTDMPCConfig(device="cpu", push_to_hub=False, frame_stack=2)
        from lerobot.policies import make_policy

        make_policy(_policy_cfg, env_cfg=DMCEnvConfig(task="cartpole-swingup"))


def test_state_buffer_windows_and_persistence(tmp_path):
    buf = SequenceBuffer(50, [], None, 5, 1)
    rng = np.random.default_rng(0)
    for _ in range(3):
        buf.add_episode({}, rng.normal(size=(12, 5)).astype(np.float32), rng.uniform(-1, 1, (12, 1)).astype(np.float32),
                        rng.uniform(0, 8, 12).astype(np.float32))
    spec = WindowSpec.for_phase(1, 5, "tdmpc")
    batch = buf.sample(8, spec, rng, drop_n_last_frames=5, prioritized=Prioritized())
    assert batch[STATE_KEY].shape == (8, 6, 5) and batch["action"].shape == (8, 5, 1) and GOAL_KEY not in batch
    assert not batch[f"{STATE_KEY}_is_pad"].any()  # the last 5 frames never start a window
    assert SequenceBuffer.bytes_needed(50, [], None, 5, 1) == 50 * (4 * (5 + 1 + 4) + 9)
    buf.save(tmp_path / "b.npz")
    back = SequenceBuffer.load(tmp_path / "b.npz")
    assert back.image_shape is None and back.image_keys == [] and len(back) == 36
    assert np.array_equal(back.states[:36], buf.states[:36]) and np.array_equal(back.rewards, buf.rewards)


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_train_resume_save_load_and_lerobot_eval(tmp_path):
    out = tmp_path / "run"
    cfg_path = "configs/dmc/cartpole-swingup.json"
    _run([sys.executable, "-m", "lerobot_gcvrl.scripts.train", f"--config_path={cfg_path}", f"--output_dir={out}",
          "--online.agent_steps=250", *TINY])
    evals = list(csv.DictReader(open(out / "eval_log.csv")))
    assert [int(r["step"]) for r in evals] == [125, 250]
    assert all(float(r["avg_return"]) > 0 for r in evals)  # the suite's dense reward, summed over an episode
    summary = json.loads((out / "summary.json").read_text())
    assert summary["updates"] == 125 + 125 and summary["buffer_frames"] == 250  # seed_steps at once, then 1 per step
    train_cfg = json.loads((out / "checkpoints/last/pretrained_model/train_config.json").read_text())
    assert train_cfg["dataset"] is None and train_cfg["online"]["prioritized_replay"] is True

    # Resume with a larger budget and a lower learning rate: continues from the checkpoint with its buffer, and the
    # learning rate given at resume is the one that runs (not the one in the saved optimizer state).
    proc = _run([sys.executable, "-m", "lerobot_gcvrl.scripts.train",
                 f"--config_path={out}/checkpoints/last/pretrained_model/train_config.json", "--resume=true",
                 "--online.agent_steps=375", "--policy.optimizer_lr=0.0005"])
    assert "learning rate 0.001 -> 0.0005 (--policy.optimizer_lr)" in proc.stdout
    groups = json.loads((out / "checkpoints/last/training_state/optimizer_param_groups.json").read_text())
    assert [g["lr"] for g in groups] == [0.0005]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agent_steps"] == 375 and summary["buffer_frames"] == 375 and summary["updates"] == 375
    assert [int(r["step"]) for r in csv.DictReader(open(out / "eval_log.csv"))] == [125, 250, 375]

    # Save/load: the checkpoint's policy acts as the one that wrote it (same weights, same seeded plan).
    from lerobot.policies import make_policy
    from lerobot.configs.policies import PreTrainedConfig

    ckpt = out / "checkpoints/last/pretrained_model"
    pcfg = PreTrainedConfig.from_pretrained(ckpt)
    pcfg.pretrained_path = ckpt
    env_cfg = DMCEnvConfig(task="cartpole-swingup")
    a, b = make_policy(pcfg, env_cfg=env_cfg), make_policy(pcfg, env_cfg=env_cfg)
    obs = {STATE_KEY: torch.randn(1, 5)}
    actions = []
    for p in (a, b):
        p.eval()
        torch.manual_seed(0)
        actions.append(p.select_action(obs))
    assert torch.equal(actions[0], actions[1])
    assert int(a.training_step) == 374  # the schedules' step: that of the run's last action (0-based)

    proc = _run([str(BIN / "lerobot-eval"), f"--policy.path={ckpt}", "--env.type=dmc", "--env.task=cartpole-swingup",
                 "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false", "--policy.device=cpu",
                 f"--output_dir={tmp_path / 'eval'}"])
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1 and info["overall"]["avg_sum_reward"] > 0, proc.stdout[-2000:]

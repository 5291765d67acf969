"""The "bc" phase asks lerobot-train only for the frames BC uses; the "tdmpc" phase keeps its frame_stack + H windows.

BC (MoDem phase 1) trains pi(h(aug(stack of o_0))) on a_0, so in the bc phase the config requests frames
-(frame_stack-1) .. 0 for every observation.* key and no action/reward windows. lerobot-train then decodes frame_stack
frames per video per sample instead of frame_stack + H (benchmarks/bench_lerobot_train.py measures the difference).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tests.policies.conftest import GOAL_KEY, IMAGE_KEY, make_tiny_dataset, tiny_config

BIN = Path(sys.executable).parent


@pytest.mark.parametrize("frame_stack,horizon", [(2, 5), (3, 2), (1, 3)])
def test_delta_indices_per_phase(frame_stack, horizon):
    bc = tiny_config(phase="bc", frame_stack=frame_stack, horizon=horizon)
    assert bc.observation_delta_indices == list(range(1 - frame_stack, 1))
    assert bc.action_delta_indices is None and bc.reward_delta_indices is None
    # The tdmpc windows are exactly what they were: o_{-(fs-1)} .. o_H, a_0 .. a_{H-1}, r_0 .. r_{H-1}.
    td = tiny_config(phase="tdmpc", frame_stack=frame_stack, horizon=horizon)
    assert td.observation_delta_indices == list(range(1 - frame_stack, horizon + 1))
    assert td.action_delta_indices == list(range(horizon))
    assert td.reward_delta_indices == list(range(horizon))
    # One definition: the delta indices, the replay buffer's spec and the policy's slices all come from config.window.
    from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec

    for cfg in (bc, td):
        assert WindowSpec.from_policy_config(cfg) == cfg.window
        assert cfg.window.index(0) == frame_stack - 1  # o_0's stack ends here, in either phase
    assert td.window.index(1) == frame_stack and td.window.index(horizon) == len(td.observation_delta_indices) - 1


def _lerobot_train_dataset(root, config):
    """The dataset as lerobot-train's make_dataset builds it (LeRobot's own resolve_delta_timestamps)."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    meta = LeRobotDatasetMetadata("local/tiny", root=root)
    delta = resolve_delta_timestamps(config, meta)
    return delta, LeRobotDataset("local/tiny", root=root, delta_timestamps=delta)


def test_bc_dataset_items_hold_only_the_bc_frames(tiny_dataset_root):
    delta, ds = _lerobot_train_dataset(tiny_dataset_root, tiny_config(phase="bc"))
    assert set(delta) == {IMAGE_KEY, GOAL_KEY, "observation.state"}  # no action / next.reward windows
    assert all(v == [-1 / 50, 0.0] for v in delta.values())
    item = ds[5]
    assert item[IMAGE_KEY].shape == (2, 3, 32, 32) and item[GOAL_KEY].shape == (2, 3, 32, 32)
    assert item["observation.state"].shape == (2, 30) and item["action"].shape == (28,)
    assert f"{IMAGE_KEY}_is_pad" in item and "action_is_pad" not in item

    delta_td, ds_td = _lerobot_train_dataset(tiny_dataset_root, tiny_config(phase="tdmpc"))
    assert set(delta_td) == {IMAGE_KEY, GOAL_KEY, "observation.state", "action", "next.reward"}
    item_td = ds_td[5]
    assert item_td[IMAGE_KEY].shape == (2 + 3, 3, 32, 32) and item_td["action"].shape == (3, 28)
    # Same frames where the windows overlap: the stack of o_0 and a_0.
    assert torch.equal(item[IMAGE_KEY], item_td[IMAGE_KEY][:2])
    assert torch.equal(item["action"], item_td["action"][0])


@pytest.mark.parametrize("use_goal_image", [False, True])
def test_bc_loss_is_the_same_on_short_and_full_windows(tiny_dataset_root, use_goal_image):
    """Learning is unchanged: for the same samples and seed, the BC loss on the bc-phase windows equals the BC loss on
    the full tdmpc windows (which is what lerobot-train fed BC before)."""
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    short_cfg = tiny_config(phase="bc", use_goal_image=use_goal_image)
    _, short = _lerobot_train_dataset(tiny_dataset_root, short_cfg)
    _, full = _lerobot_train_dataset(tiny_dataset_root, tiny_config(phase="tdmpc"))
    idx = [0, 3, 11, 15, 16, 30, 47, 20]  # episode starts (padded o_{-1}), middles and ends

    def batch(ds):
        items = [ds[i] for i in idx]
        return {k: v for k, v in torch.utils.data.default_collate(items).items() if isinstance(v, torch.Tensor)}

    torch.manual_seed(0)
    policy = GCVRLTDMPCPolicy(short_cfg)
    losses = []
    for b in (batch(short), batch(full)):
        torch.manual_seed(1)  # the same random shifts
        loss, info = policy.forward(b)
        losses.append(loss)
    torch.testing.assert_close(losses[0], losses[1], rtol=0, atol=0)


def test_real_lerobot_train_bc_run_learns(tmp_path):
    """The real lerobot-train CLI in the bc phase: it runs on the short windows and its BC loss goes down."""
    root = make_tiny_dataset(tmp_path / "ds", n_episodes=3, n_frames=16)
    out = tmp_path / "train"
    cmd = [
        str(BIN / "lerobot-train"),
        "--policy.type=gcvrl_tdmpc",
        "--policy.phase=bc",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.latent_dim=16",
        "--policy.mlp_dim=64",
        "--policy.enc_dim=32",
        "--policy.num_channels=8",
        "--policy.horizon=3",
        "--policy.optimizer_lr=1e-3",
        "--dataset.repo_id=local/tiny",
        f"--dataset.root={root}",
        "--env.type=gcvrl_adroit",
        "--env.task=door",
        "--env.image_size=32",
        "--steps=60",
        "--batch_size=16",
        "--num_workers=0",
        "--log_freq=10",
        "--env_eval_freq=100000",
        "--save_freq=60",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    log = proc.stdout + proc.stderr
    (tmp_path / "train.log").write_text(log)
    assert proc.returncode == 0, log[-4000:]
    losses = [float(x) for x in re.findall(r"step:\S+ .*? loss:([0-9.eE+-]+)", log)]
    assert len(losses) == 6, log[-4000:]
    assert losses[-1] < 0.7 * losses[0], losses
    ckpt = out / "checkpoints" / "000060" / "pretrained_model"
    assert (ckpt / "model.safetensors").exists()
    assert '"phase": "bc"' in (ckpt / "config.json").read_text()

"""Fixtures for the gcvrl_tdmpc tests: a tiny LeRobotDataset (door-shaped, 32 px) and a tiny policy config."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

import lerobot_gcvrl  # noqa: E402,F401  (registers gcvrl_tdmpc)

torch.set_num_threads(1)

IMG, STATE_DIM, ACTION_DIM = 32, 30, 28  # door-shaped vectors, tiny images
IMAGE_KEY, GOAL_KEY = "observation.images.image", "observation.images.goal"


def make_tiny_dataset(root, n_episodes: int = 3, n_frames: int = 16, seed: int = 0, fps: int = 50):
    """A LeRobotDataset with the project's keys. Actions follow a smooth function of the state, so BC can learn them;
    the image brightness encodes the frame index, so the world model has something to predict."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        IMAGE_KEY: {"dtype": "video", "shape": (IMG, IMG, 3), "names": ["height", "width", "channels"]},
        GOAL_KEY: {"dtype": "video", "shape": (IMG, IMG, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (STATE_DIM,), "names": None},
        "action": {"dtype": "float32", "shape": (ACTION_DIM,), "names": None},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }
    ds = LeRobotDataset.create("local/tiny", fps=fps, features=features, root=root, use_videos=True)
    rng = np.random.default_rng(seed)
    proj = rng.normal(size=(STATE_DIM, ACTION_DIM)).astype(np.float32) / np.sqrt(STATE_DIM)
    goal = (rng.uniform(size=(IMG, IMG, 3)) * 255).astype(np.uint8)
    yy, xx = np.mgrid[0:IMG, 0:IMG]
    for ep in range(n_episodes):
        state = rng.normal(size=STATE_DIM).astype(np.float32)
        for t in range(n_frames):
            blob = np.exp(-(((xx - 4 - 1.5 * t) ** 2 + (yy - 8 - ep * 6) ** 2) / 20.0))
            image = np.stack([blob * 255, np.full_like(blob, 8 * t), np.full_like(blob, 60 * ep)], -1).astype(np.uint8)
            action = np.tanh(state @ proj).astype(np.float32)
            success = t >= n_frames - 3
            ds.add_frame(
                {
                    IMAGE_KEY: image,
                    GOAL_KEY: goal,
                    "observation.state": state.copy(),
                    "action": action,
                    "next.reward": np.array([float(success) - 1.0], np.float32),
                    "next.success": np.array([success]),
                    "next.done": np.array([t == n_frames - 1]),
                    "task": "open the door",
                }
            )
            state = (0.9 * state + 0.1 * np.concatenate([action, action[:2]])).astype(np.float32)
        ds.save_episode()
    ds.finalize()
    return root


@pytest.fixture(scope="session")
def tiny_dataset_root(tmp_path_factory):
    return make_tiny_dataset(tmp_path_factory.mktemp("ds") / "tiny")


def tiny_config(**overrides):
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig

    kwargs = dict(
        device="cpu",
        input_features={
            IMAGE_KEY: PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
            GOAL_KEY: PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
            "observation.state": PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
        latent_dim=16,
        mlp_dim=64,
        enc_dim=32,
        num_channels=8,
        horizon=3,
        num_samples=32,
        num_elites=8,
        num_pi_trajs=4,
        iterations=2,
        push_to_hub=False,
    )
    kwargs.update(overrides)
    return GCVRLTDMPCConfig(**kwargs)


def load_window_dataset(root, config):
    """The dataset in lerobot-train's format for this config (delta_timestamps from the *_delta_indices)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    fps = 50
    keys = {
        IMAGE_KEY: config.observation_delta_indices,
        GOAL_KEY: config.observation_delta_indices,
        "observation.state": config.observation_delta_indices,
        "action": config.action_delta_indices,
        "next.reward": config.reward_delta_indices,
    }
    # As LeRobot's resolve_delta_timestamps: a key whose indices are None comes as the frame's own value.
    delta = {k: [i / fps for i in idx] for k, idx in keys.items() if idx is not None}
    return LeRobotDataset("local/tiny", root=root, delta_timestamps=delta)


def fixed_batches(root, config, n_batches: int = 2, batch_size: int = 8, seed: int = 0):
    """A few collated batches (decoded once, reused across steps to keep the tests fast)."""
    ds = load_window_dataset(root, config)
    gen = torch.Generator().manual_seed(seed)
    loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=True, generator=gen, num_workers=0)
    out = []
    for i, batch in enumerate(loader):
        if i >= n_batches:
            break
        out.append({k: v for k, v in batch.items() if isinstance(v, torch.Tensor)})
    return out

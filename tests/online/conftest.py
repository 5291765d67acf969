"""Tiny real inputs for the online loop: a LeRobotDataset of real env episodes (with sim states). The session
fixtures tiny_door_dataset and tiny_vip are in tests/conftest.py."""

from __future__ import annotations

import numpy as np

import lerobot_gcvrl  # noqa: F401

IMAGE_SIZE = 32
EPISODE_LENGTH = 6


def make_door_dataset(root, n_episodes=2, image_size=IMAGE_SIZE, episode_length=EPISODE_LENGTH, seed=0):
    from lerobot.datasets import LeRobotDataset

    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv

    env = GoalImageAdroitEnv(task="door", image_size=image_size, episode_length=episode_length)
    img = {"dtype": "video", "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]}
    features = {
        "observation.images.image": img,
        "observation.images.goal": img,
        "observation.state": {"dtype": "float32", "shape": (30,), "names": None},
        "action": {"dtype": "float32", "shape": (28,), "names": None},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
        "sim_state": {"dtype": "float64", "shape": (env.sim_state_size,), "names": None},
    }
    ds = LeRobotDataset.create("local/tiny_door", fps=50, features=features, root=root, use_videos=True)
    rng = np.random.default_rng(seed)
    for e in range(n_episodes):
        obs, _ = env.reset(seed=seed + e)
        for t in range(episode_length):
            sim = env.get_sim_state()
            action = rng.uniform(-1, 1, 28).astype(np.float32)
            next_obs, reward, _, truncated, info = env.step(action)
            ds.add_frame({
                "observation.images.image": obs["pixels"]["image"], "observation.images.goal": obs["pixels"]["goal"],
                "observation.state": obs["agent_pos"], "action": action,
                "next.reward": np.array([reward], np.float32), "next.success": np.array([info["is_success"]]),
                "next.done": np.array([truncated]), "sim_state": sim, "task": env.task_description,
            })
            obs = next_obs
        ds.save_episode()
    ds.finalize()
    env.close()
    return root

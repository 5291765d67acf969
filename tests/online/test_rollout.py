"""Batched evaluation (`run_episodes`: many envs, one policy call per step) keeps exactly what the shared loop
(`envs.rollout.rollout`) keeps for each of its envs."""

from __future__ import annotations

from dataclasses import fields, replace

import gymnasium as gym
import numpy as np

import lerobot_gcvrl  # noqa: F401  (MUJOCO_GL before mujoco)
from lerobot_gcvrl.envs.rollout import rollout
from lerobot_gcvrl.online.rollout import ONLINE, run_episodes

GYM_ID, SIZE, LENGTH = "lerobot_gcvrl/AdroitDoorGoalImage-v0", 32, 3


def policy(obs):  # deterministic in the observation: the same actions in lockstep and one env at a time
    return (0.5 * np.tanh(obs["agent_pos"][:28] * 3.0)).astype(np.float32)


class BatchActor:
    def reset(self):
        pass

    def act_batch(self, observations):
        return np.stack([policy(o) for o in observations])


def test_run_episodes_equals_rollout_per_env():
    envs = [gym.make(GYM_ID, disable_env_checker=True, image_size=SIZE, episode_length=LENGTH, render_size=48),
            gym.make(GYM_ID, disable_env_checker=True, image_size=SIZE, episode_length=LENGTH)]
    try:
        batched = run_episodes(envs, BatchActor(), [11, 12], n_videos=1)
        single = [rollout(env, policy, seed, keep=replace(ONLINE, video=i == 0))
                  for i, (env, seed) in enumerate(zip(envs, [11, 12]))]
    finally:
        for env in envs:
            env.close()
    assert batched[0].video[0].shape == (48, 96, 3) and batched[1].video is None
    for b, s in zip(batched, single):
        for f in fields(b):
            x, y = getattr(b, f.name), getattr(s, f.name)
            if isinstance(x, dict):
                assert set(x) == set(y) and all(np.array_equal(x[k], y[k]) for k in x), f.name
            elif isinstance(x, list) and x and isinstance(x[0], np.ndarray):
                assert all(np.array_equal(p, q) for p, q in zip(x, y)) and len(x) == len(y), f.name
            else:
                assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y, f.name

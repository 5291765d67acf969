"""Loading demonstrations as the learner sees them: episodes re-rendered in its own view (the online loop's D_demo,
the reward harness's clips).

Demo datasets are recorded at 224 px; the policy sees e.g. 84 px frames from the env's camera. Down-sampling the
videos would give frames that look different from what the env renders online (antialiasing, codec artefacts), so
when the dataset stores the sim state per frame we re-render every frame and the goal with the env itself: demo and
online frames are then pixel-identical renderings. Without sim states, the videos are decoded and resized.
"""

from __future__ import annotations

import numpy as np
import torch
from tqdm import tqdm

from lerobot_gcvrl.envs.rollout import Episode
from lerobot_gcvrl.features import (ACTION_KEY, EPISODE_INDEX_KEY, GOAL_KEY, IMAGE_KEY, REWARD_KEY, SIM_STATE_KEY,
                                    STATE_KEY, SUCCESS_KEY)


def _resize(frames: torch.Tensor, size: int) -> np.ndarray:
    """(N, 3, h, w) uint8 -> (N, size, size, 3) uint8, area-averaged."""
    x = frames.float() * (255.0 if frames.is_floating_point() else 1.0)
    if x.shape[-1] != size or x.shape[-2] != size:
        x = torch.nn.functional.interpolate(x, size=(size, size), mode="area")
    return x.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).numpy()


def load_demo_episodes(dataset, env=None, max_episodes: int | None = None,
                       oracle_rewards: bool = False, episodes: list[int] | None = None) -> list[Episode]:
    """Episodes of a LeRobotDataset (uint8 items) in `env`'s view when sim states are stored, else resized videos;
    one frame per action (o_0 .. o_{T-1}), as the dataset stores them.

    `env`: a GoalImageAdroitEnv with the learner's task, camera and image size (required for re-rendering).
    `episodes`: load only these episode indices (in this order); default all, the first `max_episodes`.
    `oracle_rewards`: also replay each stored (state, action) in the env for its corrected dense reward (the
    oracle_dense_reward diagnostic); needs sim states.
    """
    hf = dataset.hf_dataset
    ep_index = np.asarray(hf[EPISODE_INDEX_KEY])
    stored = sorted(set(ep_index.tolist()))
    if episodes is None:
        episodes = stored[:max_episodes]
    elif missing := sorted(set(episodes) - set(stored)):
        raise ValueError(f"Dataset {dataset.repo_id} has no episode(s) {missing}; it stores {stored}.")
    has_sim_state = SIM_STATE_KEY in dataset.meta.features and env is not None
    if oracle_rewards and not has_sim_state:
        raise ValueError(f"Dataset {dataset.repo_id} has no {SIM_STATE_KEY!r} per frame (or no env was given): "
                         "online.oracle_dense_reward cannot label its transitions.")
    out = []
    for ep in tqdm(episodes, desc="loading demos", leave=False):
        rows = np.flatnonzero(ep_index == ep)
        cols = hf.select(rows.tolist()).with_format("numpy")
        states = np.asarray(cols[STATE_KEY], np.float32)
        actions = np.asarray(cols[ACTION_KEY], np.float32)
        rewards = np.asarray(cols[REWARD_KEY], np.float32).reshape(-1)
        success = np.asarray(cols[SUCCESS_KEY], bool).reshape(-1)
        oracle = None
        if has_sim_state:
            sim = np.asarray(cols[SIM_STATE_KEY], np.float64)
            frames = []
            for s in sim:
                env.set_sim_state(s)
                frames.append(env.camera_frame())
            oracle = (np.array([env.oracle_reward_of(s, a) for s, a in zip(sim, actions)], np.float32)
                      if oracle_rewards else None)
            env.set_sim_state(sim[0])
            goal = env.render_goal_state()
            frames = np.stack(frames)
        else:
            items = [dataset[int(i)] for i in rows]
            frames = _resize(torch.stack([it[IMAGE_KEY] for it in items]), _size(env, items))
            goal = _resize(items[0][GOAL_KEY][None], frames.shape[1])[0]
        out.append(Episode(frames=frames, goal=goal, actions=actions, sparse_rewards=rewards, successes=success,
                           states=states, oracle_rewards=oracle))
    if not out:
        raise ValueError(f"Dataset {dataset.repo_id} has no episodes.")
    return out


def _size(env, items) -> int:
    return env.image_size if env is not None else int(items[0][IMAGE_KEY].shape[-1])

"""The videos an in-domain VIP encoder trains on (`lerobot-gcvrl-train-vip`, results/vip's studies): demo dataset
episodes and clips made with the real env (state-interpolated door episodes, random-policy episodes, object-progress
videos), from the same clip makers the reward is judged with (eval_episodes.py, object_progress.py). Env-made
training clips use env seeds from SYNTH_TRAIN_SEED0 on; eval_vip_reward's held-out ones from 1000 on."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.errors import VideoSourceError
from lerobot_gcvrl.features import IMAGE_KEY
from lerobot_gcvrl.reward_eval.eval_episodes import dataset_episodes, interpolated_door_episode, random_policy_episode
from lerobot_gcvrl.reward_eval.object_progress import demo_qpos, object_progress_episode

SYNTH_TRAIN_SEED0 = 0  # seeds 0.. for training episodes; eval_vip_reward uses seeds from 1000 on (held out)


def with_goal(ep, copies: int, source: str = "env") -> np.ndarray:
    """The clip's frames followed by `copies` goal images: the episode's goal image ("env") or its last frame."""
    if copies <= 0:
        return ep.frames
    goal = ep.frames[-1] if source == "last_frame" else ep.goal
    if goal.shape != ep.frames.shape[1:]:
        raise ValueError(f"{ep.source}: goal image {goal.shape} and frames {ep.frames.shape[1:]} differ in size.")
    return np.concatenate([ep.frames, np.repeat(goal[None], copies, axis=0)])


def until_first_success(ep, min_frames: int = 3):
    """The episode's frames up to and including its first success frame (all of them if it never succeeds).

    `ep.success` is a dataset's `next.success`: row t says whether s_{t+1} succeeds, so the first frame showing
    success is s_{t+1} for the first such t."""
    if ep.success is None or not np.any(ep.success):
        return ep
    first = int(np.argmax(np.asarray(ep.success, bool))) + 1
    ep.frames = ep.frames[: max(first + 1, min_frames)]
    ep.success = np.asarray(ep.success)[: len(ep.frames)]
    return ep


def _env(task: str, image_size: int, camera: str | None):
    return GoalImageAdroitEnv(task=task, image_size=image_size, camera=camera or "view_1")


def dataset_videos(roots: Sequence[str | Path], repo_id: str | None, episodes: list[int] | None, image_key: str,
                   camera_env_of, until_success: bool, append_goal: int, append_goal_source: str):
    """Every picked episode of each dataset root (re-rendered through `camera_env_of()` when it gives an env)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lazy: lerobot.datasets takes ~0.7 s to import

    videos, sources, datasets = [], [], []
    for root in roots:
        root = Path(root)
        ds = LeRobotDataset(repo_id or f"local/{root.name}", root=root)
        datasets.append(ds)
        camera_env = camera_env_of()
        try:
            clips = dataset_episodes(ds, episodes, image_key=image_key, env=camera_env)
        finally:
            if camera_env is not None:
                camera_env.close()
        for ep in clips:
            if until_success:
                ep = until_first_success(ep)
            videos.append(with_goal(ep, append_goal, append_goal_source))
            sources.append(ep.source)
    return videos, sources, datasets


def collect_videos(datasets: Sequence[str | Path] = (), repo_id: str | None = None,
                   train_episodes: list[int] | None = None, image_key: str = IMAGE_KEY, *, task: str = "door",
                   env_image_size: int = 84, camera: str | None = None, episode_length: int | None = None,
                   until_success: bool = False, append_goal: int = 0, append_goal_source: str = "env",
                   synthetic_door: int = 0, random_episodes: int = 0, object_progress: int = 0,
                   redraw: float = 0.5) -> tuple[list, list[str], int]:
    """Training videos, their source names, and how many of them (the first ones) are dataset episodes.

    datasets: LeRobotDataset roots (repo_id, default local/<folder name>), their `train_episodes` (None: all);
    camera: re-render dataset episodes from their sim states through this camera of `task`'s scene at
    env_image_size (None: the dataset videos, view_1); until_success: cut each at its first success frame;
    append_goal: that many goal images after each successful clip (append_goal_source "env" or "last_frame");
    synthetic_door / random_episodes / object_progress: that many env-made clips (object_progress moves `task`'s
    object to its goal while the hand takes the first dataset's demo poses, a new one with probability `redraw`)."""
    camera_env_of = (lambda: None) if camera is None else (lambda: _env(task, env_image_size, camera))
    videos, sources, loaded = dataset_videos(datasets, repo_id, train_episodes, image_key, camera_env_of,
                                             until_success, append_goal, append_goal_source)
    n_dataset = len(videos)
    if object_progress:
        if not loaded:
            raise VideoSourceError("--object-progress needs --dataset: its videos take the hand poses of the demos.")
        more = object_progress_videos(loaded[0], object_progress, task, env_image_size, camera, episode_length,
                                      redraw, append_goal, append_goal_source)
        videos += more[0]
        sources += more[1]
    if synthetic_door:
        env = _env("door", env_image_size, camera)
        for i in range(synthetic_door):
            ep = interpolated_door_episode(env, SYNTH_TRAIN_SEED0 + i, episode_length)
            videos.append(with_goal(ep, append_goal, append_goal_source))
            sources.append(ep.source)
        env.close()
    if random_episodes:
        env = _env(task, env_image_size, camera)
        for i in range(random_episodes):
            ep = random_policy_episode(env, SYNTH_TRAIN_SEED0 + i, episode_length)
            videos.append(ep.frames)
            sources.append(ep.source)
        env.close()
    if not videos:
        raise VideoSourceError("No training data: pass --dataset and/or --synthetic-door / --random-episodes / "
                               "--object-progress.")
    return videos, sources, n_dataset


def object_progress_videos(dataset, n: int, task: str, image_size: int, camera: str | None,
                           episode_length: int | None, redraw: float, append_goal: int,
                           append_goal_source: str) -> tuple[list, list[str]]:
    """`n` object-progress videos on env seeds SYNTH_TRAIN_SEED0.. with the hand poses of `dataset`'s demos, each
    ending with `append_goal` goal images."""
    env = _env(task, image_size, camera)
    videos, sources = [], []
    try:
        try:
            poses = demo_qpos(dataset, env)
        except ValueError as err:
            raise VideoSourceError(f"--object-progress: {err} (is --task {task} right?)") from None
        for i in tqdm(range(n), desc=f"object-progress videos ({task})"):
            ep = object_progress_episode(env, poses, SYNTH_TRAIN_SEED0 + i, episode_length, redraw=redraw)
            videos.append(with_goal(ep, append_goal, append_goal_source))
            sources.append(ep.source)
    finally:
        env.close()
    return videos, sources


def video_weights(n_videos: int, n_dataset: int, demo_share: float | None) -> list[float] | None:
    """Per-video sampling weights giving dataset episodes `demo_share` of the samples (None = uniform)."""
    if demo_share is None:
        return None
    if not 0.0 < demo_share < 1.0:
        raise VideoSourceError(f"--demo-share must be in (0, 1), got {demo_share}.")
    if n_dataset == 0 or n_dataset == n_videos:
        raise VideoSourceError("--demo-share needs both --dataset episodes and env-made episodes.")
    return [demo_share / n_dataset] * n_dataset + [(1 - demo_share) / (n_videos - n_dataset)] * (n_videos - n_dataset)

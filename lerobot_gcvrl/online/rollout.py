"""Episodes in the env: acting through LeRobot's processors, recording frames, evaluating success and videos."""

from __future__ import annotations

import json
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation

from lerobot_gcvrl.video import side_by_side, write_mp4


@dataclass
class Episode:
    frames: np.ndarray  # (T+1, H, W, 3) uint8: o_0 .. o_T
    goal: np.ndarray  # (H, W, 3) uint8
    states: np.ndarray  # (T+1, D) float32
    actions: np.ndarray  # (T, A) float32
    sparse_rewards: np.ndarray  # (T,)
    successes: np.ndarray  # (T,) bool, per step
    seed: int
    video: list[np.ndarray] | None = None
    # For analysis only (never trained on): the simulator's dense reward and task progress (e.g. door_hinge) per step.
    dense_rewards: np.ndarray | None = None
    progress: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def success(self) -> bool:
        return bool(self.successes.any())

    @property
    def first_success(self) -> int | None:
        hits = np.flatnonzero(self.successes)
        return int(hits[0]) + 1 if len(hits) else None


@dataclass
class Timer:
    """Seconds spent per part of the loop (env+render, VIP, planning, updates, ...)."""

    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))

    def add(self, key: str, t0: float) -> float:
        now = time.perf_counter()
        self.seconds[key] += now - t0
        return now


def observation_batch(obs: dict) -> dict:
    """One env observation as the batched float dict LeRobot policies take (lerobot's own conversion)."""
    batched = {"pixels": {k: v[None] for k, v in obs["pixels"].items()}, "agent_pos": obs["agent_pos"][None]}
    return preprocess_observation(batched)


class PolicyActor:
    """Acts with a LeRobot policy through its pre/post processors, as lerobot-eval's rollout does."""

    def __init__(self, policy, preprocessor, postprocessor, **select_kwargs):
        self.policy, self.pre, self.post, self.kwargs = policy, preprocessor, postprocessor, select_kwargs

    def reset(self) -> None:
        self.policy.reset()

    def __call__(self, obs: dict) -> np.ndarray:
        batch = self.pre(observation_batch(obs))
        with torch.no_grad():
            action = self.policy.select_action(batch, **self.kwargs)
        action = self.post(action)
        return action[0].detach().cpu().numpy().astype(np.float32)


def run_episode(env, act: Callable[[dict], np.ndarray], seed: int, record_video: bool = False,
                timer: Timer | None = None, on_step: Callable[[], None] | None = None) -> Episode:
    """One full episode; `act(obs)` gives actions. Timings go to timer["act"] and timer["env"]."""
    timer = timer or Timer()
    base = env.unwrapped
    obs, _ = env.reset(seed=seed)
    if hasattr(act, "reset"):
        act.reset()
    frames, states, actions, rewards, successes = [obs["pixels"]["image"]], [obs["agent_pos"]], [], [], []
    dense, progress = [], defaultdict(list)
    progress_keys = tuple(base.task_progress()) if hasattr(base, "task_progress") else ()
    goal = obs["pixels"]["goal"]
    video = [side_by_side(base.render(), goal)] if record_video else None
    done = False
    while not done:
        t0 = time.perf_counter()
        if on_step is not None:
            on_step()
        action = act(obs)
        t0 = timer.add("act", t0)
        obs, reward, terminated, truncated, info = env.step(action)
        timer.add("env", t0)
        frames.append(obs["pixels"]["image"])
        states.append(obs["agent_pos"])
        actions.append(action)
        rewards.append(reward)
        successes.append(bool(info["is_success"]))
        dense.append(float(info.get("dense_reward", np.nan)))
        for key in progress_keys:
            progress[key].append(float(info[key]))
        if record_video:
            video.append(side_by_side(base.render(), goal))
        done = terminated or truncated
    return Episode(np.stack(frames), goal, np.stack(states), np.stack(actions).astype(np.float32),
                   np.asarray(rewards, np.float32), np.asarray(successes), seed, video,
                   np.asarray(dense, np.float32), {k: np.asarray(v, np.float32) for k, v in progress.items()})


def evaluate(env, actor: PolicyActor, n_episodes: int, seed: int, out_dir: Path | None = None,
             n_videos: int = 0, desc: str = "eval") -> dict:
    """Success rate and return over n_episodes (policy in eval mode: MPPI acts on its mean); per-episode JSON and
    mp4s (policy view | goal image) under out_dir."""
    from tqdm import tqdm

    policy = actor.policy
    was_training = policy.training
    policy.eval()
    episodes, videos = [], []
    t_start = time.perf_counter()
    for i in tqdm(range(n_episodes), desc=desc, leave=False):
        ep = run_episode(env, actor, seed + i, record_video=out_dir is not None and i < n_videos)
        row = {"episode": i, "seed": seed + i, "success": ep.success, "return": float(ep.sparse_rewards.sum()),
               "length": len(ep), "first_success_step": ep.first_success,
               "dense_return": float(ep.dense_rewards.sum()),
               **{f"final_{k}": float(v[-1]) for k, v in ep.progress.items()}}
        if ep.video is not None:
            path = write_mp4(Path(out_dir) / "videos" / f"eval_episode_{i}.mp4", ep.video,
                             fps=env.unwrapped.metadata["render_fps"])
            row["video"] = str(path)
            videos.append(str(path))
        episodes.append(row)
    policy.train(was_training)
    result = {
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "avg_return": float(np.mean([e["return"] for e in episodes])),
        "avg_dense_return": float(np.mean([e["dense_return"] for e in episodes])),
        "n_episodes": n_episodes,
        "eval_s": time.perf_counter() - t_start,
        "episodes": episodes,
        "videos": videos,
    }
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        tmp = Path(out_dir) / ".eval_info.json.tmp"
        tmp.write_text(json.dumps(result, indent=2))
        tmp.replace(Path(out_dir) / "eval_info.json")
    return result

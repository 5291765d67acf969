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
    # The corrected dense reward (info["oracle_reward"]): what the oracle_dense_reward diagnostic trains on.
    oracle_rewards: np.ndarray | None = None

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
        return self.act_batch([obs])[0]

    def act_batch(self, observations: list[dict]) -> np.ndarray:
        """(n, A) actions for n envs' observations in one policy call (MPPI plans for all of them at once)."""
        stacked = {"pixels": {k: np.stack([o["pixels"][k] for o in observations]) for k in observations[0]["pixels"]},
                   "agent_pos": np.stack([o["agent_pos"] for o in observations])}
        batch = self.pre(preprocess_observation(stacked))
        with torch.no_grad():
            action = self.policy.select_action(batch, **self.kwargs)
        action = self.post(action)
        return action.detach().cpu().numpy().astype(np.float32)


def _video_frame(env) -> np.ndarray:
    """Video frame: the env's render() (at its render_size) beside the goal image at the same size."""
    base = env.unwrapped
    frame = base.render()
    goal = base.goal_video_frame() if hasattr(base, "goal_video_frame") else base.goal_image
    return side_by_side(frame, goal)


def run_episode(env, act: Callable[[dict], np.ndarray], seed: int, record_video: bool = False,
                timer: Timer | None = None, on_step: Callable[[], None] | None = None) -> Episode:
    """One full episode; `act(obs)` gives actions. Timings go to timer["act"] and timer["env"]."""
    timer = timer or Timer()
    base = env.unwrapped
    obs, _ = env.reset(seed=seed)
    if hasattr(act, "reset"):
        act.reset()
    frames, states, actions, rewards, successes = [obs["pixels"]["image"]], [obs["agent_pos"]], [], [], []
    dense, oracle, progress = [], [], defaultdict(list)
    progress_keys = tuple(base.task_progress()) if hasattr(base, "task_progress") else ()
    goal = obs["pixels"]["goal"]
    video = [_video_frame(env)] if record_video else None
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
        oracle.append(float(info.get("oracle_reward", np.nan)))
        for key in progress_keys:
            progress[key].append(float(info[key]))
        if record_video:
            video.append(_video_frame(env))
        done = terminated or truncated
    return Episode(np.stack(frames), goal, np.stack(states), np.stack(actions).astype(np.float32),
                   np.asarray(rewards, np.float32), np.asarray(successes), seed, video,
                   np.asarray(dense, np.float32), {k: np.asarray(v, np.float32) for k, v in progress.items()},
                   np.asarray(oracle, np.float32))


def run_episodes(envs: list, actor: PolicyActor, seeds: list[int], n_videos: int = 0) -> list[Episode]:
    """len(envs) episodes in lockstep, one policy call per step for all of them (the planner's batch dimension);
    the first n_videos record videos. An env whose episode ended keeps its last observation (its actions unused)."""
    actor.reset()
    obs = [env.reset(seed=s)[0] for env, s in zip(envs, seeds)]
    progress_keys = [tuple(env.unwrapped.task_progress()) if hasattr(env.unwrapped, "task_progress") else ()
                     for env in envs]
    rec = [dict(frames=[o["pixels"]["image"]], states=[o["agent_pos"]], actions=[], rewards=[], successes=[],
                dense=[], progress=defaultdict(list), video=[_video_frame(env)] if i < n_videos else None)
           for i, (env, o) in enumerate(zip(envs, obs))]
    done = [False] * len(envs)
    while not all(done):
        actions = actor.act_batch(obs)
        for i, env in enumerate(envs):
            if done[i]:
                continue
            obs[i], reward, terminated, truncated, info = env.step(actions[i])
            r = rec[i]
            r["frames"].append(obs[i]["pixels"]["image"])
            r["states"].append(obs[i]["agent_pos"])
            r["actions"].append(actions[i])
            r["rewards"].append(reward)
            r["successes"].append(bool(info["is_success"]))
            r["dense"].append(float(info.get("dense_reward", np.nan)))
            for key in progress_keys[i]:
                r["progress"][key].append(float(info[key]))
            if r["video"] is not None:
                r["video"].append(_video_frame(env))
            done[i] = terminated or truncated
    return [Episode(np.stack(r["frames"]), o["pixels"]["goal"], np.stack(r["states"]),
                    np.stack(r["actions"]).astype(np.float32), np.asarray(r["rewards"], np.float32),
                    np.asarray(r["successes"]), s, r["video"], np.asarray(r["dense"], np.float32),
                    {k: np.asarray(v, np.float32) for k, v in r["progress"].items()})
            for r, o, s in zip(rec, obs, seeds)]


def evaluate(env, actor: PolicyActor, n_episodes: int, seed: int, out_dir: Path | None = None,
             n_videos: int = 0, desc: str = "eval") -> dict:
    """Success rate and return over n_episodes on seeds seed, seed + 1, ... (policy in eval mode: MPPI acts on its
    mean); per-episode JSON and mp4s (policy view | goal image) under out_dir.

    `env` is one env (episodes one after the other) or a list of envs: then len(env) episodes run at once, planned
    as one batch (on a CPU ~1.8x faster per episode for 10 envs at the CPU config)."""
    from tqdm import tqdm

    envs = list(env) if isinstance(env, (list, tuple)) else [env]
    policy = actor.policy
    was_training = policy.training
    policy.eval()
    episodes, videos = [], []
    t_start = time.perf_counter()
    n_videos = n_videos if out_dir is not None else 0
    with tqdm(total=n_episodes, desc=desc, leave=False) as bar:
        for start in range(0, n_episodes, len(envs)):
            chunk = envs[: min(len(envs), n_episodes - start)]
            seeds = [seed + start + j for j in range(len(chunk))]
            for j, ep in enumerate(run_episodes(chunk, actor, seeds, max(0, n_videos - start))):
                i = start + j
                row = {"episode": i, "seed": seeds[j], "success": ep.success, "return": float(ep.sparse_rewards.sum()),
                       "length": len(ep), "first_success_step": ep.first_success,
                       "dense_return": float(ep.dense_rewards.sum()),
                       **{f"final_{k}": float(v[-1]) for k, v in ep.progress.items()}}
                if ep.video is not None:
                    name = f"eval_episode_{i}_{'success' if ep.success else 'fail'}.mp4"
                    path = write_mp4(Path(out_dir) / "videos" / name, ep.video,
                                     fps=chunk[j].unwrapped.metadata["render_fps"])
                    row["video"] = str(path)
                    videos.append(str(path))
                episodes.append(row)
            bar.update(len(chunk))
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

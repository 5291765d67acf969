"""The one episode type and the one episode loop of every place that steps the env.

Online rollouts and evals (`online/rollout.py`), expert demo recording (`demos/record.py`), reward-evaluation and
held-out benchmark episodes (`reward_eval/eval_episodes.py`, `reward_eval/heldout.py`) and the render script
(`scripts/render_episodes.py`) all run `rollout`; they differ only in what they keep (`Keep`), when they stop
(`max_steps`, `stop`) and how they act. Batched evaluation steps many envs itself but records each episode with the
same `EpisodeRecorder`.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from lerobot_gcvrl.features import ENV_GOAL, ENV_IMAGE, ENV_PIXELS_KEY, ENV_STATE_KEY
from lerobot_gcvrl.video import side_by_side


@dataclass
class Episode:
    """Observations o_0 .. o_T and the T actions between them. A rollout keeps o_T (T+1 frames, states, sim states);
    a dataset stores one frame per action, o_0 .. o_{T-1} (`one_per_action`). What was not kept is None or empty."""

    frames: np.ndarray | None  # (T+1 or T, H, W, 3) uint8, the policy's view (None: not kept, or a state-only env)
    goal: np.ndarray | None  # (H, W, 3) uint8 (None: a state-only env)
    actions: np.ndarray  # (T, A) float32
    sparse_rewards: np.ndarray  # (T,) float32, the env's reward: success - 1 after each action (DMControl: its own)
    successes: np.ndarray  # (T,) bool, success after each action
    seed: int | None = None
    states: np.ndarray | None = None  # (T+1 or T, D) float32 proprioception
    sim_states: np.ndarray | None = None  # (T+1 or T, S) float64 env.get_sim_state()
    video: list[np.ndarray] | None = None  # per observation: render() beside the goal image
    # For analysis only (never trained on): the simulator's dense reward and task progress (e.g. door_hinge) per step.
    dense_rewards: np.ndarray | None = None
    progress: dict[str, np.ndarray] = field(default_factory=dict)
    # The corrected dense reward (info["oracle_reward"]): what the oracle_dense_reward diagnostic trains on.
    oracle_rewards: np.ndarray | None = None
    extra: list = field(default_factory=list)  # Keep.extra(env) per observation
    stopped: bool = False  # ended by rollout's `stop`
    info: dict = field(default_factory=dict)  # seed, source, wall time, ... (demo datasets' per-episode metadata)

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def success(self) -> bool:
        """MoDem's episode success: the task was solved at some step (sticky)."""
        return bool(self.successes.any())

    @property
    def first_success(self) -> int | None:
        """Agent step (1-based) of the first success, None if never."""
        hits = np.flatnonzero(self.successes)
        return int(hits[0]) + 1 if len(hits) else None

    def one_per_action(self) -> "Episode":
        """The episode as a LeRobotDataset stores it: frame, state and sim state t are those before action t."""
        n = len(self)
        cut = {k: getattr(self, k)[:n] for k in ("frames", "states", "sim_states") if getattr(self, k) is not None}
        return replace(self, **cut)

    def summary(self) -> dict:
        return {**self.info, "length": len(self), "first_success": self.first_success,
                "success_steps": int(self.successes.sum()), "final_success": bool(self.successes[-1])}


@dataclass(frozen=True)
class Keep:
    """What a rollout keeps besides actions, sparse rewards and successes."""

    frames: bool = True  # the policy's view of every observation
    states: bool = True  # proprioception of every observation
    sim_states: bool = False  # env.get_sim_state() of every observation (demo recording)
    video: bool = False  # render() beside the goal image, at the env's render_size (eval videos, render script)
    diagnostics: bool = False  # per-step dense and oracle rewards, task progress
    extra: Callable[[Any], Any] | None = None  # anything else per observation, from the env


@dataclass
class Timer:
    """Seconds spent per part of the loop (env+render, VIP, planning, updates, ...)."""

    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))

    def add(self, key: str, t0: float) -> float:
        now = time.perf_counter()
        self.seconds[key] += now - t0
        return now


def video_frame(env) -> np.ndarray:
    """Video frame: the env's render() (at its render_size) beside the goal image at the same size (alone where the
    env has no goal image)."""
    base = env.unwrapped
    frame = base.render()
    if not hasattr(base, "goal_video_frame") and not hasattr(base, "goal_image"):
        return frame
    goal = base.goal_video_frame() if hasattr(base, "goal_video_frame") else base.goal_image
    return side_by_side(frame, goal)


class EpisodeRecorder:
    """Per-step bookkeeping of one episode: what `keep` asks for, from the observations and infos the env gives."""

    def __init__(self, env, obs: dict, seed: int | None, keep: Keep):
        self.env, self.base, self.seed, self.keep = env, env.unwrapped, seed, keep
        # State-only envs (DMControl) have no "pixels": no frames, no goal image.
        self.has_pixels = ENV_PIXELS_KEY in obs
        self.goal = obs[ENV_PIXELS_KEY][ENV_GOAL] if self.has_pixels else None
        self.frames, self.states, self.sim_states, self.video, self.extra = [], [], [], [], []
        self.actions, self.rewards, self.successes, self.dense, self.oracle = [], [], [], [], []
        self.progress = defaultdict(list)
        has_progress = keep.diagnostics and hasattr(self.base, "task_progress")
        self.progress_keys = tuple(self.base.task_progress()) if has_progress else ()
        self._observe(obs)

    def _observe(self, obs: dict) -> None:
        keep = self.keep
        if keep.frames and self.has_pixels:
            self.frames.append(obs[ENV_PIXELS_KEY][ENV_IMAGE])
        if keep.states:
            self.states.append(obs[ENV_STATE_KEY])
        if keep.sim_states:
            self.sim_states.append(self.base.get_sim_state())
        if keep.video:
            self.video.append(video_frame(self.env))
        if keep.extra is not None:
            self.extra.append(keep.extra(self.base))

    def step(self, action: np.ndarray, obs: dict, reward: float, info: dict) -> None:
        """Record one env.step: the action taken and what it returned."""
        self.actions.append(action)
        self.rewards.append(reward)
        self.successes.append(bool(info["is_success"]))
        if self.keep.diagnostics:
            self.dense.append(float(info.get("dense_reward", np.nan)))
            self.oracle.append(float(info.get("oracle_reward", np.nan)))
            for key in self.progress_keys:
                self.progress[key].append(float(info[key]))
        self._observe(obs)

    def episode(self, stopped: bool = False) -> Episode:
        keep = self.keep
        actions = (np.stack(self.actions).astype(np.float32) if self.actions
                   else np.zeros((0, *self.base.action_space.shape), np.float32))
        diag = keep.diagnostics
        return Episode(
            frames=np.stack(self.frames) if keep.frames and self.has_pixels else None, goal=self.goal, actions=actions,
            sparse_rewards=np.asarray(self.rewards, np.float32), successes=np.asarray(self.successes, bool),
            seed=self.seed, states=np.stack(self.states) if keep.states else None,
            sim_states=np.stack(self.sim_states) if keep.sim_states else None,
            video=self.video if keep.video else None,
            dense_rewards=np.asarray(self.dense, np.float32) if diag else None,
            progress={k: np.asarray(v, np.float32) for k, v in self.progress.items()},
            oracle_rewards=np.asarray(self.oracle, np.float32) if diag else None,
            extra=self.extra, stopped=stopped)


def rollout(env, act: Callable[[dict], np.ndarray], seed: int, keep: Keep = Keep(), max_steps: int | None = None,
            stop: Callable[[Any, dict], bool] | None = None, timer: Timer | None = None,
            on_step: Callable[[], None] | None = None) -> Episode:
    """One episode from env.reset(seed=seed), acting with `act(obs)` (its `reset()`, if any, runs right after the env's
    reset). It ends when the env ends it, after `max_steps` actions, or when `stop(env, info)` holds after a step.
    `on_step()` runs before each action; timings go to timer["act"] and timer["env"]."""
    timer = timer or Timer()
    obs, _ = env.reset(seed=seed)
    if hasattr(act, "reset"):
        act.reset()
    rec = EpisodeRecorder(env, obs, seed, keep)
    done, stopped = max_steps is not None and max_steps <= 0, False
    while not done:
        t0 = time.perf_counter()
        if on_step is not None:
            on_step()
        action = act(obs)
        t0 = timer.add("act", t0)
        obs, reward, terminated, truncated, info = env.step(action)
        timer.add("env", t0)
        rec.step(action, obs, reward, info)
        stopped = stop is not None and bool(stop(env.unwrapped, info))
        done = terminated or truncated or stopped or (max_steps is not None and len(rec.actions) >= max_steps)
    return rec.episode(stopped)

"""Sequence replay buffer for TD-MPC: whole episodes in, episode-aware (H+1)-step windows out.

LeRobot's `lerobot.rl.ReplayBuffer` stores single (s, a, r, s') transitions as float32; TD-MPC's loss (Eq. 2) needs
windows of H+1 consecutive steps, and Adroit images at 84-224 px must stay uint8 to fit 100K steps in memory.

Windows come out in exactly the format `LeRobotDataset(..., delta_timestamps=...)` gives `lerobot-train`: for each
key a (B, T, ...) tensor at the requested frame offsets, indices clamped to the episode, and a `<key>_is_pad` mask
for offsets outside it. So one policy `forward` serves both the offline CLI and the online loop.

Layout: a ring of `capacity` frames (agent steps). Frame t of an episode holds o_t, a_t and r_t = r(o_t, a_t, o_t+1),
as in LeRobot datasets. Each episode also stores its goal image once. When full, the oldest frames are overwritten.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lerobot_gcvrl.features import (ACTION_KEY, EPISODE_INDEX_KEY, GOAL_KEY, INDEX_KEY, PER_WEIGHT_KEY, REWARD_KEY,
                                    STATE_KEY)
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec


PRIORITY_EPS = 1e-6  # TD-MPC / MoDem: a priority never reaches 0 once the frame has been trained on


def to_chw(frames: np.ndarray) -> np.ndarray:
    """(N, H, W, 3) frames, as envs render them, in the buffer's (N, 3, H, W) layout."""
    return np.ascontiguousarray(frames.transpose(0, 3, 1, 2))


@dataclass(frozen=True)
class Prioritized:
    """Prioritized replay as TD-MPC and MoDem use it (`per: true`): a window starts at frame i with probability
    p_i^alpha / sum_j p_j^alpha, p_i its last L1 TD error (new frames: the highest priority so far), and its loss is
    weighted by (N P(i))^-beta / max over the batch."""

    alpha: float = 0.6
    beta: float = 0.4


class SequenceBuffer:
    """Episodes of uint8 images, float32 states/actions/rewards, sampled as padded windows.

    image_keys: camera keys stored per frame (e.g. "observation.images.image"); the goal image is stored per episode
    under GOAL_KEY. Sampled windows stay uint8 (B, T, 3, H, W) with one goal (B, 3, H, W) per sample: the policy casts
    them on its first pass over the pixels, so no float32 copy of every frame (4x the bytes) is ever made.
    """

    def __init__(self, capacity: int, image_keys: list[str], image_shape: tuple[int, int, int] | None, state_dim: int,
                 action_dim: int):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if image_keys and (image_shape is None or len(image_shape) != 3 or image_shape[0] != 3):
            raise ValueError(f"image_shape must be (3, H, W), got {image_shape}")
        self.capacity = int(capacity)
        self.image_keys = list(image_keys)
        # No cameras (state-only tasks, e.g. DMControl): no frames and no goal images are stored.
        self.image_shape = tuple(image_shape) if image_keys else None
        self.state_dim, self.action_dim = state_dim, action_dim
        self.images = {k: np.zeros((capacity, *image_shape), np.uint8) for k in self.image_keys}
        self.states = np.zeros((capacity, state_dim), np.float32)
        self.actions = np.zeros((capacity, action_dim), np.float32)
        self.rewards = np.zeros(capacity, np.float32)  # the reward the learner trains on (VIP and/or sparse)
        self.sparse_rewards = np.zeros(capacity, np.float32)
        self.vip_rewards = np.zeros(capacity, np.float32)
        self.successes = np.zeros(capacity, bool)
        self.episode_of = np.full(capacity, -1, np.int64)  # episode number of each ring slot
        self.steps_to_end = np.zeros(capacity, np.int64)  # T - 1 - t of each slot's frame
        self.priorities = np.zeros(capacity, np.float32)  # prioritized replay (unused by uniform sampling)
        # Per episode (absolute frame counters, never wrapped): first frame and length; goal image.
        self.episode_starts: list[int] = []
        self.episode_lengths: list[int] = []
        self.goals: list[np.ndarray] = []
        self.total_frames = 0  # frames ever added (absolute counter)

    # ----------------------------------------------------------------------------------------- size
    def __len__(self) -> int:
        return min(self.total_frames, self.capacity)

    @property
    def num_episodes(self) -> int:
        return len(self.episode_starts)

    @property
    def max_priority(self) -> float:
        """The highest priority among the live frames (1 while empty), what new frames enter with."""
        if len(self) == 0:
            return 1.0
        return float(self.priorities[self._slot(self.live_frames())].max())

    @property
    def oldest_frame(self) -> int:
        return max(0, self.total_frames - self.capacity)

    @staticmethod
    def bytes_needed(capacity, image_keys, image_shape, state_dim, action_dim) -> int:
        pixels = len(image_keys) * int(np.prod(image_shape)) if image_keys else 0
        per_frame = pixels + 4 * (state_dim + action_dim + 4) + 1 + 8
        return capacity * per_frame

    # ----------------------------------------------------------------------------------------- writing
    def add_episode(self, images: dict[str, np.ndarray], states: np.ndarray, actions: np.ndarray,
                    rewards: np.ndarray, sparse_rewards: np.ndarray | None = None,
                    vip_rewards: np.ndarray | None = None, successes: np.ndarray | None = None,
                    goal: np.ndarray | None = None) -> int:
        """Append one episode of T frames (images (T, 3, H, W) uint8). Returns its episode number."""
        T = len(actions)
        if T == 0:
            raise ValueError("Empty episode.")
        if T > self.capacity:
            raise ValueError(f"Episode of {T} frames does not fit a buffer of capacity {self.capacity}.")
        if set(images) != set(self.image_keys):
            raise ValueError(f"Episode images have keys {sorted(images)}, buffer expects {self.image_keys}.")
        for k, v in images.items():
            if v.dtype != np.uint8 or v.shape != (T, *self.image_shape):
                raise ValueError(f"{k}: expected uint8 {(T, *self.image_shape)}, got {v.dtype} {v.shape}.")
        for name, arr, shape in (("states", states, (T, self.state_dim)), ("actions", actions, (T, self.action_dim)),
                                 ("rewards", rewards, (T,))):
            if np.shape(arr) != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {np.shape(arr)}.")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contain NaN or inf.")
        if not self.image_keys:
            goal = None  # state-only: nothing to condition on
        elif goal is None or goal.dtype != np.uint8 or goal.shape != self.image_shape:
            raise ValueError(f"goal: expected uint8 {self.image_shape}, got "
                             f"{None if goal is None else (goal.dtype, goal.shape)}.")
        ep = self.num_episodes
        slots = (self.total_frames + np.arange(T)) % self.capacity
        for k, v in images.items():
            self.images[k][slots] = v
        self.states[slots] = states
        self.actions[slots] = actions
        self.rewards[slots] = rewards
        self.sparse_rewards[slots] = 0.0 if sparse_rewards is None else sparse_rewards
        self.vip_rewards[slots] = 0.0 if vip_rewards is None else vip_rewards
        self.successes[slots] = False if successes is None else successes
        self.episode_of[slots] = ep
        self.steps_to_end[slots] = T - 1 - np.arange(T)
        self.priorities[slots] = self.max_priority  # new data is replayed soon (TD-MPC: the current maximum)
        self.episode_starts.append(self.total_frames)
        self.episode_lengths.append(T)
        if goal is not None:
            self.goals.append(goal)
        self.total_frames += T
        return ep

    def live_frames(self) -> np.ndarray:
        return np.arange(self.oldest_frame, self.total_frames)

    def _slot(self, frames: np.ndarray) -> np.ndarray:
        return frames % self.capacity

    # ----------------------------------------------------------------------------------------- sampling
    def sample(self, batch_size: int, spec: WindowSpec, rng: np.random.Generator,
               drop_n_last_frames: int = 0, prioritized: Prioritized | None = None) -> dict[str, torch.Tensor]:
        """B windows starting at uniformly drawn live frames, never in the last `drop_n_last_frames` of an episode
        (as LeRobot's EpisodeAwareSampler; MoDem gives them priority 0). Images uint8 (the policy scales them).
        With `prioritized`, starts are drawn by priority and the batch carries their weights under PER_WEIGHT_KEY."""
        if len(self) == 0:
            raise RuntimeError("Cannot sample from an empty buffer.")
        if prioritized is not None:
            return self._sample_prioritized(batch_size, spec, rng, drop_n_last_frames, prioritized)
        starts = rng.integers(self.oldest_frame, self.total_frames, size=batch_size)
        if drop_n_last_frames > 0:
            ok = self.steps_to_end[self._slot(self.live_frames())] >= drop_n_last_frames
            if not ok.any():  # episodes shorter than the drop: fall back to every frame
                return self.windows(starts, spec)
            bad = self.steps_to_end[self._slot(starts)] < drop_n_last_frames
            while bad.any():  # rejection sampling keeps the draw uniform over the allowed frames
                starts[bad] = rng.integers(self.oldest_frame, self.total_frames, size=int(bad.sum()))
                bad = self.steps_to_end[self._slot(starts)] < drop_n_last_frames
        return self.windows(starts, spec)

    def _sample_prioritized(self, batch_size: int, spec: WindowSpec, rng: np.random.Generator,
                            drop_n_last_frames: int, per: Prioritized) -> dict[str, torch.Tensor]:
        live = self.live_frames()
        slots = self._slot(live)
        p = self.priorities[slots].astype(np.float64) ** per.alpha
        if drop_n_last_frames > 0:
            allowed = self.steps_to_end[slots] >= drop_n_last_frames
            if allowed.any():  # else episodes shorter than the drop: every frame may start (as uniform sampling)
                p[~allowed] = 0.0
        if not p.sum() > 0:
            p[:] = 1.0
        probs = p / p.sum()
        pick = rng.choice(len(live), size=batch_size, p=probs)
        weights = (len(live) * probs[pick]) ** -per.beta
        batch = self.windows(live[pick], spec)
        batch[PER_WEIGHT_KEY] = torch.from_numpy((weights / weights.max()).astype(np.float32))
        return batch

    def update_priorities(self, frames: np.ndarray, priorities: np.ndarray) -> None:
        """New priorities (per-window L1 TD errors) for windows that started at these absolute frames; frames
        overwritten since they were sampled are skipped."""
        frames, priorities = np.asarray(frames, np.int64), np.asarray(priorities, np.float64)
        if frames.shape != priorities.shape:
            raise ValueError(f"{frames.shape} frames but {priorities.shape} priorities.")
        if not np.all(np.isfinite(priorities)) or (priorities < 0).any():
            raise ValueError("Priorities must be finite and >= 0.")
        keep = (frames >= self.oldest_frame) & (frames < self.total_frames)
        if keep.any():
            self.priorities[self._slot(frames[keep])] = priorities[keep] + PRIORITY_EPS

    def windows(self, starts: np.ndarray, spec: WindowSpec) -> dict[str, torch.Tensor]:
        eps = self.episode_of[self._slot(starts)]
        ep_first = np.maximum(np.asarray(self.episode_starts)[eps], self.oldest_frame)
        ep_last = np.asarray(self.episode_starts)[eps] + np.asarray(self.episode_lengths)[eps] - 1

        def query(offsets):
            q = starts[:, None] + np.asarray(offsets)[None, :]
            pad = (q < ep_first[:, None]) | (q > ep_last[:, None])
            return self._slot(np.clip(q, ep_first[:, None], ep_last[:, None])), torch.from_numpy(pad)

        batch: dict[str, torch.Tensor] = {}
        obs_idx, obs_pad = query(spec.observation)
        for k in self.image_keys:
            batch[k] = torch.from_numpy(self.images[k][obs_idx])  # (B, T, 3, H, W) uint8
            batch[f"{k}_is_pad"] = obs_pad
        if self.image_keys:  # (B, 3, H, W) uint8, once per sample
            batch[GOAL_KEY] = torch.from_numpy(np.stack([self.goals[e] for e in eps]))
        batch[STATE_KEY] = torch.from_numpy(self.states[obs_idx])
        batch[f"{STATE_KEY}_is_pad"] = obs_pad
        act_idx, act_pad = query(spec.action or (0,))  # None (no window): frame 0's own, as a 1-step window
        batch[ACTION_KEY] = torch.from_numpy(self.actions[act_idx])
        batch[f"{ACTION_KEY}_is_pad"] = act_pad
        rew_idx, rew_pad = query(spec.reward or (0,))
        batch[REWARD_KEY] = torch.from_numpy(self.rewards[rew_idx])
        batch[f"{REWARD_KEY}_is_pad"] = rew_pad
        batch[EPISODE_INDEX_KEY] = torch.from_numpy(eps)
        batch[INDEX_KEY] = torch.from_numpy(starts)
        return batch

    # ----------------------------------------------------------------------------------------- persistence
    def save(self, path: str | Path) -> None:
        """Write the buffer to one .npz file atomically (temp file, then rename)."""
        path = Path(path)
        live = self._slot(self.live_frames())
        arrays = {f"img::{k}": v[live] for k, v in self.images.items()}
        arrays.update(states=self.states[live], actions=self.actions[live], rewards=self.rewards[live],
                      sparse_rewards=self.sparse_rewards[live], vip_rewards=self.vip_rewards[live],
                      successes=self.successes[live], episode_of=self.episode_of[live],
                      steps_to_end=self.steps_to_end[live], priorities=self.priorities[live],
                      episode_starts=np.asarray(self.episode_starts, np.int64),
                      episode_lengths=np.asarray(self.episode_lengths, np.int64),
                      meta=np.asarray([self.capacity, self.total_frames, self.state_dim, self.action_dim,
                                       int(bool(self.image_keys)), *(self.image_shape or ())], np.int64))
        # meta[4]: goals stored (1 with cameras; 0 state-only, then no image shape follows)
        if self.goals:
            arrays["goals"] = np.stack(self.goals)
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | Path, capacity: int | None = None) -> "SequenceBuffer":
        """Read a saved buffer. `capacity` larger than the saved one grows it (a resumed run given more agent steps
        keeps every frame) when nothing was evicted yet; otherwise the saved capacity stays."""
        with np.load(path) as z:
            saved_capacity, total, state_dim, action_dim, _goals_stored, *shape = z["meta"].tolist()
            capacity = capacity if capacity is not None and capacity > saved_capacity and total <= saved_capacity \
                else saved_capacity
            keys = [k[len("img::"):] for k in z.files if k.startswith("img::")]
            buf = cls(capacity, keys, tuple(shape) if shape else None, state_dim, action_dim)
            buf.total_frames = total
            live = buf._slot(buf.live_frames())
            for k in keys:
                buf.images[k][live] = z[f"img::{k}"]
            for name in ("states", "actions", "rewards", "sparse_rewards", "vip_rewards", "successes", "episode_of",
                         "steps_to_end"):
                getattr(buf, name)[live] = z[name]
            if "priorities" in z.files:  # buffers saved before prioritized replay: every frame at priority 1
                buf.priorities[live] = z["priorities"]
            else:
                buf.priorities[live] = 1.0
            buf.episode_starts = z["episode_starts"].tolist()
            buf.episode_lengths = z["episode_lengths"].tolist()
            buf.goals = list(z["goals"]) if "goals" in z.files else []
        return buf

"""The goal-conditioned VIP reward: V(s; g) = -||phi(s) - phi(g)||_2 and the rewards built from it.

Reward of the transition (s_t, a_t, s_{t+1}), times `scale`:
- mode "value": r_t = V(s_{t+1}; g)                    (the raw value, as in the paper's V(s; g));
- mode "delta": r_t = V(s_{t+1}; g) - V(s_t; g)        (the potential difference VIP's project page and TorchRL's
  VIPRewardTransform use for RL; sums to V(s_T) - V(s_0) over an episode).

The goal embedding is computed once per goal image (a small content-keyed cache); frames are embedded in batches
under inference mode. `relabel_dataset` gives every transition of a LeRobotDataset a VIP reward for a chosen goal.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from lerobot_gcvrl.features import EPISODE_INDEX_KEY, GOAL_KEY, IMAGE_KEY
from lerobot_gcvrl.rewards.preprocessing import Layout, as_uint8_nchw
from lerobot_gcvrl.rewards.vip_model import VIPEncoder

RewardMode = Literal["value", "delta"]
REWARD_MODES = ("value", "delta")


def vip_value(embeddings: torch.Tensor, goal_embedding: torch.Tensor) -> torch.Tensor:
    """V(s; g) = -||phi(s) - phi(g)||_2 for embeddings (N, D) and a goal embedding (D,) or (N, D)."""
    if embeddings.ndim != 2:
        raise ValueError(f"embeddings must be (N, D), got {tuple(embeddings.shape)}.")
    if goal_embedding.shape[-1] != embeddings.shape[-1]:
        raise ValueError(f"goal embedding dim {goal_embedding.shape[-1]} != frame embedding dim {embeddings.shape[-1]}.")
    return -torch.linalg.vector_norm(embeddings - goal_embedding, dim=-1)


def rewards_from_values(values: np.ndarray | torch.Tensor, mode: RewardMode = "value", scale: float = 1.0):
    """Rewards r_0..r_{T-1} of an episode from its values V(s_0; g)..V(s_T; g) (T+1 of them)."""
    if mode not in REWARD_MODES:
        raise ValueError(f"reward mode must be one of {REWARD_MODES}, got {mode!r}.")
    if len(values) < 2:
        raise ValueError(f"Need the values of at least 2 frames (s_0, s_1) to make a reward, got {len(values)}.")
    rewards = values[1:] if mode == "value" else values[1:] - values[:-1]
    return rewards * scale


def _goal_key(goal: np.ndarray | torch.Tensor) -> str:
    array = goal.detach().cpu().numpy() if isinstance(goal, torch.Tensor) else np.asarray(goal)
    return hashlib.blake2b(np.ascontiguousarray(array).tobytes(), digest_size=16).hexdigest() + str(array.shape)


class VIPReward:
    """VIP rewards for frames given a goal image; the object the online loop and the relabeller call.

    frames: uint8, batched, in `layout` ("NHWC" for env observations, "NCHW" for torch images); a goal is one
    uint8 image in the same layout without the batch axis (HxWx3 for NHWC).
    """

    def __init__(
        self,
        encoder: VIPEncoder,
        mode: RewardMode = "value",  # the method's reward, r_t = V(s_{t+1}; g) (the online loop's default too)
        scale: float = 1.0,
        batch_size: int = 64,
        layout: Layout = "NHWC",
        goal_cache_size: int = 32,
    ):
        if mode not in REWARD_MODES:
            raise ValueError(f"reward mode must be one of {REWARD_MODES}, got {mode!r}.")
        self.encoder = encoder.eval()
        self.mode, self.scale, self.batch_size, self.layout = mode, float(scale), batch_size, layout
        self._goal_cache: OrderedDict[str, torch.Tensor] = OrderedDict()
        self._goal_cache_size = goal_cache_size
        self.goal_embeddings_computed = 0  # how many goal images went through the encoder (tests, logs)

    # --------------------------------------------------------------------------------------- embeddings
    def embed(self, frames, layout: Layout | None = None) -> torch.Tensor:
        """phi of a batch of uint8 frames, (N, D) float32 on CPU."""
        return self.encoder.embed(frames, layout or self.layout, self.batch_size).float().cpu()

    def goal_embedding(self, goal, layout: Layout | None = None) -> torch.Tensor:
        """phi(g), (D,); computed once per distinct goal image and cached."""
        if goal.ndim != 3:
            raise ValueError(f"A goal is one image (3 dims, e.g. HxWx3), got shape {tuple(goal.shape)}.")
        key = _goal_key(goal)
        if key in self._goal_cache:
            self._goal_cache.move_to_end(key)
            return self._goal_cache[key]
        emb = self.embed(goal[None], layout)[0]
        self.goal_embeddings_computed += 1
        self._goal_cache[key] = emb
        while len(self._goal_cache) > self._goal_cache_size:
            self._goal_cache.popitem(last=False)
        return emb

    # --------------------------------------------------------------------------------------- values and rewards
    def values(self, frames, goal, layout: Layout | None = None) -> np.ndarray:
        """V(s; g) for each frame, (N,) float32."""
        return vip_value(self.embed(frames, layout), self.goal_embedding(goal, layout)).numpy()

    def episode_rewards(self, frames, goal, layout: Layout | None = None) -> np.ndarray:
        """Rewards r_0..r_{T-1} of an episode whose observations s_0..s_T are `frames` (T+1 frames), (T,) float32."""
        return rewards_from_values(self.values(frames, goal, layout), self.mode, self.scale).astype(np.float32)


# ----------------------------------------------------------------------------------------------- datasets
def episode_frames(dataset, episode_index: int, key: str) -> torch.Tensor:
    """All frames of one episode of a LeRobotDataset for camera `key`, uint8 NCHW, decoded in one pass."""
    meta = dataset.meta
    ep = meta.episodes[episode_index]
    start, stop = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
    if key in meta.video_keys:
        from lerobot.datasets.video_utils import decode_video_frames  # lazy: lerobot.datasets takes ~0.7 s to import

        timestamps = [float(ep[f"videos/{key}/from_timestamp"]) + i / meta.fps for i in range(stop - start)]
        frames = decode_video_frames(
            dataset.root / meta.get_video_file_path(episode_index, key),
            timestamps,
            dataset.tolerance_s,
            getattr(dataset, "_video_backend", None),
            return_uint8=True,
        )
        return frames.reshape(stop - start, *frames.shape[-3:])
    if key not in meta.features:
        raise KeyError(f"{key!r} is not a feature of this dataset; cameras: {meta.camera_keys}.")
    rows = _rows_of_episode(dataset, episode_index)
    images = [dataset[int(i)][key] for i in rows]
    frames = torch.stack(images)
    return frames if frames.dtype == torch.uint8 else (frames * 255).round().clamp(0, 255).to(torch.uint8)


def _rows_of_episode(dataset, episode_index: int) -> np.ndarray:
    episode_col = np.asarray(dataset.hf_dataset.with_format(None)[EPISODE_INDEX_KEY])
    return np.flatnonzero(episode_col == episode_index)


@dataclass
class RelabelResult:
    """VIP values and rewards for every transition (row) of a dataset, aligned on the dataset's `index` column."""

    index: np.ndarray  # (N,) int64, the dataset's absolute frame index of each row
    episode_index: np.ndarray  # (N,) int64
    values: np.ndarray  # (N,) float32, V(s_t; g) of the row's observation
    rewards: np.ndarray  # (N,) float32, the row's reward r_t (see relabel_dataset)

    def as_dict(self) -> dict[int, float]:
        return dict(zip(self.index.tolist(), self.rewards.tolist()))


def relabel_dataset(
    dataset,
    reward: VIPReward,
    goal: np.ndarray | str = "dataset",
    image_key: str = IMAGE_KEY,
    goal_key: str = GOAL_KEY,
    episodes: list[int] | None = None,
) -> RelabelResult:
    """VIP reward of every transition of a LeRobotDataset for a chosen goal.

    goal: an HxWx3 uint8 image used for every episode; "dataset" = each episode's own goal image (the first frame
    of `goal_key`); "last_frame" = each episode's final observation.
    Row t holds s_t and a_t; its reward uses s_{t+1} from row t+1. A LeRobotDataset does not store the
    observation after an episode's last action, so the last row uses s_{t+1} := s_t ("value": V(s_t), "delta": 0).
    """
    if isinstance(goal, str) and goal not in ("dataset", "last_frame"):
        raise ValueError(f"goal must be an image, 'dataset' or 'last_frame', got {goal!r}.")
    episodes = list(range(dataset.meta.total_episodes)) if episodes is None else list(episodes)
    parts = []
    for ep in episodes:
        frames = episode_frames(dataset, ep, image_key)
        if isinstance(goal, str) and goal == "dataset":
            goal_img = episode_frames(dataset, ep, goal_key)[0]
            layout = "NCHW"
        elif isinstance(goal, str):
            goal_img, layout = frames[-1], "NCHW"
        else:
            goal_img, layout = as_uint8_nchw(goal[None], "NHWC")[0], "NCHW"
        values = reward.values(frames, goal_img, layout)
        padded = np.concatenate([values, values[-1:]])  # s_{T} := s_{T-1} for the last row
        rewards = rewards_from_values(padded, reward.mode, reward.scale).astype(np.float32)
        meta_ep = dataset.meta.episodes[ep]
        start, stop = int(meta_ep["dataset_from_index"]), int(meta_ep["dataset_to_index"])
        parts.append((np.arange(start, stop), np.full(stop - start, ep), values.astype(np.float32), rewards))
    index, ep_idx, values, rewards = (np.concatenate(x) for x in zip(*parts))
    return RelabelResult(index.astype(np.int64), ep_idx.astype(np.int64), values, rewards)

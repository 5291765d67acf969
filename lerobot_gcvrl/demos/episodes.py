"""One demonstration episode in memory, its per-episode staging file, and writing episodes as a LeRobotDataset.

Frame t holds the observation before action t, action t, and what stepping gave (`next.reward`, `next.success`,
`next.done`), plus the sim state the frame was rendered from. An episode of T agent steps has T frames.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_gcvrl.demos.card import dataset_card
from lerobot_gcvrl.demos.features import (
    FPS,
    GOAL_KEY,
    IMAGE_KEY,
    META_FILE,
    ROBOT_TYPE,
    SIM_STATE_KEY,
    STATE_KEY,
    demo_features,
)


@dataclass
class Episode:
    images: np.ndarray  # (T, H, W, 3) uint8
    goal: np.ndarray  # (H, W, 3) uint8, the episode's goal image
    state: np.ndarray  # (T, state_dim) float32 proprioception
    action: np.ndarray  # (T, action_dim) float32 in [-1, 1]
    reward: np.ndarray  # (T,) float32 sparse reward success - 1
    success: np.ndarray  # (T,) bool, success after each action
    sim_state: np.ndarray  # (T, sim_state_size) float64
    info: dict = field(default_factory=dict)  # seed, first_success, wall_time_s, source, ...

    def __len__(self) -> int:
        return len(self.action)

    @property
    def first_success(self) -> int | None:
        """Agent step (1-based) of the first success, None if never."""
        hits = np.flatnonzero(self.success)
        return int(hits[0]) + 1 if len(hits) else None

    @property
    def successful(self) -> bool:
        """MoDem's episode success: the task was solved at some step (sticky)."""
        return bool(self.success.any())

    def summary(self) -> dict:
        return {
            **self.info,
            "length": len(self),
            "first_success": self.first_success,
            "success_steps": int(self.success.sum()),
            "final_success": bool(self.success[-1]),
        }

    def save(self, path: Path) -> None:
        arrays = {k: getattr(self, k) for k in ("images", "goal", "state", "action", "reward", "success", "sim_state")}
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, info=np.array(json.dumps(self.info)), **arrays)
        tmp.replace(path)  # a crash mid-write never leaves a half episode behind

    @classmethod
    def load(cls, path: Path) -> "Episode":
        with np.load(path) as z:
            return cls(**{k: z[k] for k in z.files if k != "info"}, info=json.loads(str(z["info"])))


def write_dataset(
    episodes: list[Episode],
    root: Path,
    repo_id: str,
    task_description: str,
    metadata: dict,
    vcodec: str = "libsvtav1",
    fps: int = FPS,
):
    """Write `episodes` as a LeRobotDataset v3 at `root` (replaced if it exists, only once the new one is complete)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:  # 0.6.1: RGBEncoderConfig picks the codec
        from lerobot.configs.video import RGBEncoderConfig
    except ImportError:  # pragma: no cover
        RGBEncoderConfig = None

    if not episodes:
        raise ValueError("No episodes to write.")
    first = episodes[0]
    features = demo_features(first.images.shape[1], first.state.shape[1], first.action.shape[1],
                             first.sim_state.shape[1])
    root = Path(root)
    tmp_root = root.with_name(root.name + ".writing")
    if tmp_root.exists():
        shutil.rmtree(tmp_root)
    kwargs = {}
    if RGBEncoderConfig is not None:
        kwargs["rgb_encoder"] = RGBEncoderConfig(vcodec=vcodec)
    ds = LeRobotDataset.create(
        repo_id, fps=fps, features=features, root=tmp_root, robot_type=ROBOT_TYPE, use_videos=True, **kwargs
    )
    for ep in episodes:
        n = len(ep)
        for t in range(n):
            ds.add_frame(
                {
                    IMAGE_KEY: ep.images[t],
                    GOAL_KEY: ep.goal,
                    STATE_KEY: ep.state[t].astype(np.float32),
                    "action": ep.action[t].astype(np.float32),
                    "next.reward": np.array([ep.reward[t]], np.float32),
                    "next.success": np.array([bool(ep.success[t])]),
                    "next.done": np.array([t == n - 1]),
                    SIM_STATE_KEY: ep.sim_state[t].astype(np.float64),
                    "task": task_description,
                }
            )
        ds.save_episode()
    ds.finalize()
    images_dir = tmp_root / "images"  # per-frame PNG scratch space of the video encoder, empty by now
    if images_dir.exists() and not any(p.is_file() for p in images_dir.rglob("*")):
        shutil.rmtree(images_dir)
    meta = {**metadata, "repo_id": repo_id, "episodes": [ep.summary() for ep in episodes]}
    (tmp_root / META_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    (tmp_root / "README.md").write_text(dataset_card(repo_id, meta, ds.meta.info))
    if root.exists():
        shutil.rmtree(root)
    tmp_root.rename(root)
    return root


def read_sim_states(root: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """All frames' sim states at full float64 precision, in dataset index order, and their episode indices.

    LeRobotDataset items (and `hf_dataset`) return float features as float32; the parquet files keep float64.
    """
    import pyarrow.parquet as pq

    tables = [pq.read_table(p, columns=["index", "episode_index", SIM_STATE_KEY])
              for p in sorted(Path(root).glob("data/chunk-*/file-*.parquet"))]
    index = np.concatenate([t.column("index").to_numpy() for t in tables])
    episode = np.concatenate([t.column("episode_index").to_numpy() for t in tables])
    states = np.concatenate([np.stack(t.column(SIM_STATE_KEY).to_numpy(zero_copy_only=False)) for t in tables])
    order = np.argsort(index)
    return states[order].astype(np.float64), episode[order]

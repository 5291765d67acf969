"""Demonstration episodes (`envs.rollout.Episode`): their staging file, and writing them as a LeRobotDataset.

Frame t holds the observation before action t, action t, and what stepping gave (`next.reward`, `next.success`,
`next.done`), plus the sim state the frame was rendered from. An episode of T agent steps has T frames.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

try:  # 0.6.1: RGBEncoderConfig picks the codec
    from lerobot.configs.video import RGBEncoderConfig
except ImportError:  # pragma: no cover
    RGBEncoderConfig = None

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
from lerobot_gcvrl.envs.rollout import Episode
from lerobot_gcvrl.features import ACTION_KEY, DONE_KEY, EPISODE_INDEX_KEY, INDEX_KEY, REWARD_KEY, SUCCESS_KEY


# The staging file's array names (one frame per action, as the dataset stores it) and the Episode fields they hold.
STAGED_ARRAYS = {"images": "frames", "goal": "goal", "state": "states", "action": "actions", "reward": "sparse_rewards",
                 "success": "successes", "sim_state": "sim_states"}


def save_episode(ep: Episode, path: Path) -> None:
    """Stage one recorded episode (`Episode.one_per_action` form) with its info."""
    arrays = {name: getattr(ep, attr) for name, attr in STAGED_ARRAYS.items()}
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, info=np.array(json.dumps(ep.info)), **arrays)
    tmp.replace(path)  # a crash mid-write never leaves a half episode behind


def load_episode(path: Path) -> Episode:
    with np.load(path) as z:
        info = json.loads(str(z["info"]))
        return Episode(**{STAGED_ARRAYS[k]: z[k] for k in z.files if k != "info"}, seed=info.get("seed"), info=info)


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
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lazy: lerobot.datasets takes ~0.7 s to import

    if not episodes:
        raise ValueError("No episodes to write.")
    first = episodes[0]
    features = demo_features(first.frames.shape[1], first.states.shape[1], first.actions.shape[1],
                             first.sim_states.shape[1])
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
                    IMAGE_KEY: ep.frames[t],
                    GOAL_KEY: ep.goal,
                    STATE_KEY: ep.states[t].astype(np.float32),
                    ACTION_KEY: ep.actions[t].astype(np.float32),
                    REWARD_KEY: np.array([ep.sparse_rewards[t]], np.float32),
                    SUCCESS_KEY: np.array([bool(ep.successes[t])]),
                    DONE_KEY: np.array([t == n - 1]),
                    SIM_STATE_KEY: ep.sim_states[t].astype(np.float64),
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
    tables = [pq.read_table(p, columns=[INDEX_KEY, EPISODE_INDEX_KEY, SIM_STATE_KEY])
              for p in sorted(Path(root).glob("data/chunk-*/file-*.parquet"))]
    index = np.concatenate([t.column(INDEX_KEY).to_numpy() for t in tables])
    episode = np.concatenate([t.column(EPISODE_INDEX_KEY).to_numpy() for t in tables])
    states = np.concatenate([np.stack(t.column(SIM_STATE_KEY).to_numpy(zero_copy_only=False)) for t in tables])
    order = np.argsort(index)
    return states[order].astype(np.float64), episode[order]

"""Videos people look at: the policy view beside the goal image, written atomically as mp4 (libx264 via PyAV)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def side_by_side(frame: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Frame and goal image next to each other (goal resized to the frame's height by nearest neighbour)."""
    if goal.shape[:2] != frame.shape[:2]:
        rows = np.linspace(0, goal.shape[0] - 1, frame.shape[0]).round().astype(int)
        cols = np.linspace(0, goal.shape[1] - 1, frame.shape[1]).round().astype(int)
        goal = goal[rows][:, cols]
    return np.concatenate([frame, goal], axis=1)


def write_mp4(path: str | Path, frames: list[np.ndarray], fps: int) -> Path:
    """Write HxWx3 uint8 frames to `path` atomically (a temp file renamed into place)."""
    from lerobot.utils.io_utils import write_video

    if not frames:
        raise ValueError("No frames to write.")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.mp4")
    write_video(tmp, frames, fps)
    os.replace(tmp, path)
    return path


def write_png(path: str | Path, image: np.ndarray) -> Path:
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.png")
    Image.fromarray(image).save(tmp)
    os.replace(tmp, path)
    return path

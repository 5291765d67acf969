import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest
import torch

torch.set_num_threads(1)


def moving_square_video(length: int = 16, size: int = 32, seed: int = 0) -> np.ndarray:
    """uint8 (T, size, size, 3): a bright square sliding from a random start to the right edge, noisy background."""
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 40, (length, size, size, 3)).astype(np.uint8)
    row = int(rng.integers(2, size - 10))
    x0 = int(rng.integers(0, size // 3))
    for t in range(length):
        x = x0 + round((size - 8 - x0) * t / (length - 1))
        frames[t, row : row + 8, x : x + 8] = (230, 200, 40)
    return frames


@pytest.fixture
def square_videos():
    return [moving_square_video(seed=s) for s in range(8)]

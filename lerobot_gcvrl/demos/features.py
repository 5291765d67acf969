"""The LeRobotDataset layout of the demonstrations (recorded or imported), shared by writer, importers and tests."""

from __future__ import annotations

from lerobot_gcvrl.features import (  # noqa: F401  (GOAL_KEY ... STATE_KEY: re-exported, the one definition)
    ACTION_KEY,
    DONE_KEY,
    GOAL_KEY,
    IMAGE_KEY,
    REWARD_KEY,
    SIM_STATE_KEY,
    STATE_KEY,
    SUCCESS_KEY,
)

FPS = 50  # control rate: 1 / (0.01 s x action repeat 2)
ROBOT_TYPE = "adroit_hand"
META_FILE = "meta/gcvrl_demos.json"  # how the demos were made (seeds, expert settings, per-episode stats, layout)


def demo_features(image_size: int, state_dim: int, action_dim: int, sim_state_size: int) -> dict:
    image = {"dtype": "video", "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]}
    return {
        IMAGE_KEY: dict(image),
        GOAL_KEY: dict(image),
        STATE_KEY: {"dtype": "float32", "shape": (state_dim,), "names": [f"q{i}" for i in range(state_dim)]},
        ACTION_KEY: {"dtype": "float32", "shape": (action_dim,), "names": [f"a{i}" for i in range(action_dim)]},
        REWARD_KEY: {"dtype": "float32", "shape": (1,), "names": None},
        SUCCESS_KEY: {"dtype": "bool", "shape": (1,), "names": None},
        DONE_KEY: {"dtype": "bool", "shape": (1,), "names": None},
        SIM_STATE_KEY: {"dtype": "float64", "shape": (sim_state_size,), "names": None},
    }


def default_repo_id(task: str) -> str:
    return f"lerobot_gcvrl/gcvrl_adroit_{task}"

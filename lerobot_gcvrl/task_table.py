"""The task table: what every part needs to know of the three Adroit tasks without importing MuJoCo (the env config,
the input checks, the sweep). envs/tasks.py adds the simulator side (TaskSpec) under the same names."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TaskInfo:
    gym_id: str  # LeRobot's EnvConfig.create_envs makes it with gym.make(gym_id, **gym_kwargs)
    episode_length: int  # agent steps (MoDem, after action repeat 2)
    state_dim: int  # proprioception (observation.state) size
    action_dim: int
    description: str  # the task string of the demo datasets


TASK_TABLE: dict[str, TaskInfo] = {
    "door": TaskInfo("lerobot_gcvrl/AdroitDoorGoalImage-v0", 100, 30, 28, "Undo the latch and swing the door open."),
    "hammer": TaskInfo("lerobot_gcvrl/AdroitHammerGoalImage-v0", 125, 36, 26,
                       "Pick up the hammer and drive the nail into the board."),
    "pen": TaskInfo("lerobot_gcvrl/AdroitPenGoalImage-v0", 50, 24, 24,
                    "Rotate the pen in the hand to the orientation shown in the goal image."),
}

# Camera names of the scenes (the renderer is envs/camera.py): the DAPG XMLs' three, a free camera per task, and
# nail_view, hammer only (mounted on the nail board).
CAMERAS = ("view_1", "fixed", "vil_camera", "free", "nail_view")

# Success thresholds. "modem" = mj_envs v0 as MoDem used them; "gymnasium" = gymnasium-robotics v1.
SUCCESS_THRESHOLDS = {
    "modem": {"door_hinge": 1.0, "nail": 0.02},
    "gymnasium": {"door_hinge": 1.35, "nail": 0.01},
}


def task_of_sizes(state_dim: int | None = None, action_dim: int | None = None) -> str | None:
    """The task whose state and/or action sizes these are (the given ones must all match), or None."""
    for name, info in TASK_TABLE.items():
        if (state_dim is None or state_dim == info.state_dim) and (action_dim is None or action_dim == info.action_dim):
            return name
    return None

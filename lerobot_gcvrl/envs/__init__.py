"""Goal-image Adroit envs, registered with gymnasium on import (mujoco is imported only when one is made)."""

import gymnasium as gym

from lerobot_gcvrl.envs.task_table import TASK_TABLE

for _task, _info in TASK_TABLE.items():
    if _info.gym_id not in gym.registry:
        gym.register(
            id=_info.gym_id,
            entry_point="lerobot_gcvrl.envs.adroit:GoalImageAdroitEnv",
            kwargs={"task": _task},
            max_episode_steps=_info.episode_length,
        )

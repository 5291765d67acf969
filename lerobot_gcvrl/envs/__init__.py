"""Goal-image Adroit envs and the DMControl state env, registered with gymnasium on import (mujoco and dm-control
are imported only when one is made)."""

import gymnasium as gym

from lerobot_gcvrl.envs.dmc import GYM_ID as DMC_GYM_ID
from lerobot_gcvrl.task_table import TASK_TABLE

for _task, _info in TASK_TABLE.items():
    if _info.gym_id not in gym.registry:
        gym.register(
            id=_info.gym_id,
            entry_point="lerobot_gcvrl.envs.adroit:GoalImageAdroitEnv",
            kwargs={"task": _task},
            max_episode_steps=_info.episode_length,
        )

if DMC_GYM_ID not in gym.registry:  # one id for every suite task: the task is a make() argument
    gym.register(id=DMC_GYM_ID, entry_point="lerobot_gcvrl.envs.dmc:DMCStateEnv")

"""Goal-image Adroit envs, registered with gymnasium on import (mujoco is imported only when one is made)."""

import gymnasium as gym

# gym ids, one per task; LeRobot's EnvConfig.create_envs makes them with gym.make(gym_id, **gym_kwargs).
GYM_IDS = {
    "door": "lerobot_gcvrl/AdroitDoorGoalImage-v0",
    "hammer": "lerobot_gcvrl/AdroitHammerGoalImage-v0",
    "pen": "lerobot_gcvrl/AdroitPenGoalImage-v0",
}
EPISODE_LENGTHS = {"door": 100, "hammer": 125, "pen": 50}  # agent steps (MoDem)
STATE_DIMS = {"door": 30, "hammer": 36, "pen": 24}
ACTION_DIMS = {"door": 28, "hammer": 26, "pen": 24}

for _task, _gym_id in GYM_IDS.items():
    if _gym_id not in gym.registry:
        gym.register(
            id=_gym_id,
            entry_point="lerobot_gcvrl.envs.adroit:GoalImageAdroitEnv",
            kwargs={"task": _task},
            max_episode_steps=EPISODE_LENGTHS[_task],
        )

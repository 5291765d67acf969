"""Planning rewards of the MPPI expert: the tasks' dense reward terms, read from a (planning) MjData.

The expert plans on privileged simulator state; the learner never sees any of it.

- door: D4RL's dense reward with the palm-to-handle sign fixed (gymnasium-robotics 1.4.2 adds +0.1 * distance,
  which rewards pushing the hand away; D4RL and gymnasium-robotics >= 1.4.3 subtract it).
- hammer: D4RL's dense reward (same sign fix) plus the probe's shaping, without which the planner rarely lifts the
  hammer: -1.0 |palm-hammer| + 2 min(hammer_z, 0.08) - 3 |head-nail| - 40 |nail-goal|.
- pen: gymnasium's dense reward plus the probe's shaping: -10 dist - 200 max(dist - 0.06, 0) + dot - 0.2 |v_pen|
  - 20 [pen_z < 0.15] (keep the pen in the palm and still while turning it).
"""

from __future__ import annotations

from typing import Callable

import mujoco
import numpy as np

from lerobot_gcvrl.envs.tasks import qpos_address


def _site_id(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)


def _body_id(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


def door_reward(model: mujoco.MjModel) -> Callable[[mujoco.MjData], float]:
    grasp, handle, hinge = _site_id(model, "S_grasp"), _site_id(model, "S_handle"), qpos_address(model, "door_hinge")

    def reward(data: mujoco.MjData) -> float:
        angle = data.qpos[hinge]
        r = -0.1 * np.linalg.norm(data.site_xpos[grasp] - data.site_xpos[handle])  # sign fixed
        r += -0.1 * (angle - 1.57) ** 2
        r += -1e-5 * float(np.dot(data.qvel, data.qvel))
        r += 2.0 * (angle > 0.2) + 8.0 * (angle > 1.0) + 10.0 * (angle > 1.35)
        return float(r)

    return reward


def hammer_reward(model: mujoco.MjModel) -> Callable[[mujoco.MjData], float]:
    hammer = _body_id(model, "Object")
    grasp, tool = _site_id(model, "S_grasp"), _site_id(model, "tool")
    nail, goal = _site_id(model, "S_target"), _site_id(model, "nail_goal")

    def reward(data: mujoco.MjData) -> float:
        hamm, palm = data.xpos[hammer], data.site_xpos[grasp]
        head, nail_pos, goal_pos = data.site_xpos[tool], data.site_xpos[nail], data.site_xpos[goal]
        palm_dist = np.linalg.norm(palm - hamm)
        head_dist = np.linalg.norm(head - nail_pos)
        goal_dist = np.linalg.norm(nail_pos - goal_pos)
        # D4RL dense reward, palm sign fixed.
        r = -0.1 * palm_dist - head_dist - 10.0 * goal_dist - 1e-2 * np.linalg.norm(data.qvel)
        r += 2.0 * (hamm[2] > 0.04 and head[2] > 0.04) + 25.0 * (goal_dist < 0.02) + 75.0 * (goal_dist < 0.01)
        # Shaping (probe): grasp, lift, bring the head over the nail, drive it.
        r += -1.0 * palm_dist + 2.0 * min(hamm[2], 0.08) - 3.0 * head_dist - 40.0 * goal_dist
        return float(r)

    return reward


def pen_reward(model: mujoco.MjModel) -> Callable[[mujoco.MjData], float]:
    obj = _body_id(model, "Object")
    eps = _site_id(model, "eps_ball")
    obj_t, obj_b = _site_id(model, "object_top"), _site_id(model, "object_bottom")
    tar_t, tar_b = _site_id(model, "target_top"), _site_id(model, "target_bottom")
    obj_vel = slice(model.nv - 6, model.nv)

    def reward(data: mujoco.MjData) -> float:
        pos = data.xpos[obj]
        dist = np.linalg.norm(pos - data.site_xpos[eps])
        axis = data.site_xpos[obj_t] - data.site_xpos[obj_b]
        target = data.site_xpos[tar_t] - data.site_xpos[tar_b]
        dot = float(np.dot(axis, target) / (np.linalg.norm(axis) * np.linalg.norm(target)))
        # gymnasium's dense reward.
        near = dist < 0.075
        r = -dist + dot + 10.0 * (near and dot > 0.9) + 50.0 * (near and dot > 0.95) - 5.0 * (pos[2] < 0.075)
        # Shaping (probe): stay at the palm, turn, don't fling or drop the pen.
        r += -10.0 * dist - 200.0 * max(dist - 0.06, 0.0) + dot
        r += -0.2 * np.linalg.norm(data.qvel[obj_vel]) - 20.0 * (pos[2] < 0.15)
        return float(r)

    return reward


PLANNING_REWARDS: dict[str, Callable[[mujoco.MjModel], Callable[[mujoco.MjData], float]]] = {
    "door": door_reward,
    "hammer": hammer_reward,
    "pen": pen_reward,
}


def pen_dropped(model: mujoco.MjModel, data: mujoco.MjData, min_z: float = 0.075) -> bool:
    """The pen left the hand (gymnasium's drop test): no planner recovers from that, so recording gives up early."""
    return bool(data.xpos[_body_id(model, "Object")][2] < min_z)

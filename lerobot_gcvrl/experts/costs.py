"""Planning rewards of the MPPI expert: the tasks' dense reward terms, read from a (planning) MjData.

The expert plans on privileged simulator state; the learner never sees any of it.

- door: D4RL's dense reward with the palm-to-handle sign fixed (gymnasium-robotics 1.4.2 adds +0.1 * distance,
  which rewards pushing the hand away; D4RL and gymnasium-robotics >= 1.4.3 subtract it).
- hammer: D4RL's dense reward (same sign fix) plus the probe's shaping, without which the planner rarely lifts the
  hammer: -1.0 |palm-hammer| + 2 min(hammer_z, 0.08) - 3 |head-nail| - 40 |nail-goal|.
- pen: gymnasium's dense reward plus shaping with weights (PEN_COST_DEFAULTS, overridden by MPPIConfig.cost). The
  defaults are the probe's -10 dist - 200 max(dist - 0.06, 0) + dot - 0.2 |v_pen| - 20 [pen_z < 0.15] (keep the pen
  in the palm and still while turning it), which never reached a target beyond 90 degrees of rotation: the angular
  damping and the flat dot at large angles hold the pen back, and turning it about one end on the palm carries its
  centre off the palm. The expert's pen settings (mppi.PEN_SETTINGS) add -w angle, damp only the linear velocity and
  keep the centre over the start horizontally (-w dist_xy).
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


# Weights of the pen planning reward; the defaults are the probe's shaping (the expert's pen settings in
# mppi.MPPIConfig.for_task may override them).
PEN_COST_DEFAULTS = {
    "dist": 10.0,  # -w |pen - start|
    "dist_hinge": 200.0,  # -w max(|pen - start| - hinge_at, 0)
    "hinge_at": 0.06,  # m
    "dist_xy": 0.0,  # -w horizontal |pen - start|: turn the pen about its centre, not about an end on the palm
    "dot": 1.0,  # +w dot(axis, target), on top of the env reward's own +dot
    "angle": 0.0,  # -w angle(axis, target) in rad (keeps a pull at large angles, where dot is flat near -1)
    "vel": 0.2,  # -w |pen velocity|, the 6 joint rates (OBJTx/y/z, OBJRx/y/z) together
    "lin_vel": 0.0,  # -w |pen linear velocity| alone (OBJTx/y/z): damps flinging but not turning
    "low": 20.0,  # -w [pen_z < low_z]
    "low_z": 0.15,  # m
    "waypoint_deg": 0.0,  # > 0: shaping pulls toward a slerp waypoint this far ahead of the pen's axis (PenReward)
}


class PenReward:
    """The pen planning reward (see the module docstring); weights from PEN_COST_DEFAULTS.

    With `waypoint_deg` > 0 the shaping's orientation terms (dot, angle) pull toward a sub-goal axis instead of the
    target: the target axis when it lies within `waypoint_deg` of the pen's axis at the start of the plan, else the
    axis `waypoint_deg` along the great circle from the pen's axis toward the target (a slerp waypoint; the expert
    calls `plan_start(data)` before each plan). The env's own reward terms always use the true target.
    """

    def __init__(self, model: mujoco.MjModel, **weights):
        unknown = set(weights) - set(PEN_COST_DEFAULTS)
        if unknown:
            raise ValueError(f"Unknown pen cost weights {sorted(unknown)}; known: {sorted(PEN_COST_DEFAULTS)}.")
        self.weights = {**PEN_COST_DEFAULTS, **weights}
        self._obj = _body_id(model, "Object")
        self._eps = _site_id(model, "eps_ball")
        self._obj_t, self._obj_b = _site_id(model, "object_top"), _site_id(model, "object_bottom")
        self._tar_t, self._tar_b = _site_id(model, "target_top"), _site_id(model, "target_bottom")
        self._vel, self._lin = slice(model.nv - 6, model.nv), slice(model.nv - 6, model.nv - 3)
        self.subgoal: np.ndarray | None = None  # unit axis the shaping pulls toward (None: the target)

    def axes(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Unit pen axis and unit target axis."""
        axis = data.site_xpos[self._obj_t] - data.site_xpos[self._obj_b]
        target = data.site_xpos[self._tar_t] - data.site_xpos[self._tar_b]
        return axis / np.linalg.norm(axis), target / np.linalg.norm(target)

    def plan_start(self, data: mujoco.MjData) -> None:
        step = np.radians(self.weights["waypoint_deg"])
        if step <= 0:
            self.subgoal = None
            return
        u, v = self.axes(data)
        self.subgoal = slerp_toward(u, v, step)

    def __call__(self, data: mujoco.MjData) -> float:
        w = self.weights
        pos = data.xpos[self._obj]
        dist = np.linalg.norm(pos - data.site_xpos[self._eps])
        axis, target = self.axes(data)
        dot = float(np.dot(axis, target))
        # gymnasium's dense reward.
        near = dist < 0.075
        r = -dist + dot + 10.0 * (near and dot > 0.9) + 50.0 * (near and dot > 0.95) - 5.0 * (pos[2] < 0.075)
        # Shaping: stay at the palm, turn (toward the sub-goal if any), don't fling or drop the pen.
        g = dot if self.subgoal is None else float(np.dot(axis, self.subgoal))
        r += -w["dist"] * dist - w["dist_hinge"] * max(dist - w["hinge_at"], 0.0) + w["dot"] * g
        if w["dist_xy"]:
            r -= w["dist_xy"] * float(np.linalg.norm(pos[:2] - data.site_xpos[self._eps][:2]))
        if w["angle"]:
            r -= w["angle"] * float(np.arccos(np.clip(g, -1.0, 1.0)))
        r += -w["vel"] * np.linalg.norm(data.qvel[self._vel]) - w["lin_vel"] * np.linalg.norm(data.qvel[self._lin])
        r -= w["low"] * (pos[2] < w["low_z"])
        return float(r)


def slerp_toward(u: np.ndarray, v: np.ndarray, max_angle: float) -> np.ndarray:
    """The unit vector `max_angle` (rad) from unit `u` along the great circle toward unit `v`; `v` if it is closer."""
    angle = float(np.arccos(np.clip(np.dot(u, v), -1.0, 1.0)))
    if angle <= max_angle or angle < 1e-6:
        return v.copy()
    ortho = v - np.dot(u, v) * u
    n = np.linalg.norm(ortho)
    if n < 1e-9:  # antiparallel: any perpendicular will do
        ortho = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
        n = np.linalg.norm(ortho)
    return np.cos(max_angle) * u + np.sin(max_angle) * ortho / n


def pen_reward(model: mujoco.MjModel, **weights) -> PenReward:
    return PenReward(model, **weights)


PLANNING_REWARDS: dict[str, Callable[[mujoco.MjModel], Callable[[mujoco.MjData], float]]] = {
    "door": door_reward,
    "hammer": hammer_reward,
    "pen": pen_reward,
}


def pen_dropped(model: mujoco.MjModel, data: mujoco.MjData, min_z: float = 0.075) -> bool:
    """The pen left the hand (gymnasium's drop test): no planner recovers from that, so recording gives up early."""
    return bool(data.xpos[_body_id(model, "Object")][2] < min_z)

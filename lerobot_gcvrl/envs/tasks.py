"""The simulator side of the three Adroit tasks: simulator class, proprioception, success tests and goal states
(what needs no MuJoCo, e.g. episode lengths and sizes, is in the task table, task_table.py).

Everything here reads or writes a gymnasium-robotics Adroit env (`inner`) through its MuJoCo model and data.
The learner never sees privileged state: `proprioception` is the only state it gets, the goal comes from an image.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np
from gymnasium_robotics.envs.adroit_hand.adroit_door import AdroitHandDoorEnv
from gymnasium_robotics.envs.adroit_hand.adroit_hammer import AdroitHandHammerEnv
from gymnasium_robotics.envs.adroit_hand.adroit_pen import AdroitHandPenEnv

from lerobot_gcvrl.task_table import SUCCESS_THRESHOLDS, TASK_TABLE, TaskInfo  # noqa: F401 (re-exported)

PEN_MAX_DIST, PEN_MIN_ORIEN = 0.075, 0.95  # same in both


def qpos_address(model: mujoco.MjModel, joint: str) -> int:
    """Index in qpos of a named joint."""
    return int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)])


def _site(inner, name: str) -> np.ndarray:
    return inner.data.site_xpos[mujoco.mj_name2id(inner.model, mujoco.mjtObj.mjOBJ_SITE, name)]


# ----------------------------------------------------------------------------- proprioception (MoDem's slices)
def door_proprio(inner) -> np.ndarray:
    return np.concatenate([inner.data.qpos[1:-2], _site(inner, "S_grasp")])  # 27 + 3


def hammer_proprio(inner) -> np.ndarray:
    qvel = np.clip(inner.data.qvel[-6:], -1.0, 1.0)
    return np.concatenate([inner.data.qpos[:-6], qvel, _site(inner, "S_grasp")])  # 27 + 6 + 3


def pen_proprio(inner) -> np.ndarray:
    # MoDem appends the desired orientation here; we don't: the goal must come from the goal image.
    return inner.data.qpos[:-6].copy()  # 24


# ----------------------------------------------------------------------------- task progress and success
def door_progress(inner) -> dict[str, float]:
    return {"door_hinge": float(inner.data.qpos[qpos_address(inner.model, "door_hinge")])}


def hammer_progress(inner) -> dict[str, float]:
    return {"nail_dist": float(np.linalg.norm(_site(inner, "S_target") - _site(inner, "nail_goal")))}


def pen_progress(inner) -> dict[str, float]:
    obj = inner.data.xpos[inner.obj_body_id]
    dist = float(np.linalg.norm(obj - _site(inner, "eps_ball")))
    obj_axis = (_site(inner, "object_top") - _site(inner, "object_bottom")) / inner.pen_length
    tar_axis = (_site(inner, "target_top") - _site(inner, "target_bottom")) / inner.tar_length
    return {"pen_dist": dist, "pen_orien": float(np.dot(obj_axis, tar_axis))}


def door_success(p: dict, th: dict) -> bool:
    return p["door_hinge"] >= th["door_hinge"]


def hammer_success(p: dict, th: dict) -> bool:
    # mj_envs v0 uses <= 0.02, gymnasium < 0.01: the difference at the boundary is immaterial.
    return p["nail_dist"] <= th["nail"] if th["nail"] > 0.01 else p["nail_dist"] < th["nail"]


def pen_success(p: dict, th: dict) -> bool:
    return p["pen_dist"] < PEN_MAX_DIST and p["pen_orien"] > PEN_MIN_ORIEN


# ----------------------------------------------------------------------------- goal states
def door_goal_state(inner) -> None:
    """Door swung open past every success angle (hinge at its 1.57 rad stop, latch turned) at this episode's door."""
    qpos = inner.data.qpos
    qpos[qpos_address(inner.model, "door_hinge")] = 1.57
    qpos[qpos_address(inner.model, "latch")] = 1.0


def hammer_goal_state(inner) -> None:
    """Nail driven home (slide at its 0.09 m stop) in this episode's board."""
    inner.data.qpos[qpos_address(inner.model, "nail_dir")] = 0.09


def _intrinsic_xyz_angles(rot: np.ndarray) -> np.ndarray:
    """Angles (a, b, c) with rot = Rx(a) @ Ry(b) @ Rz(c): the order MuJoCo applies OBJRx, OBJRy, OBJRz."""
    b = np.arcsin(np.clip(rot[0, 2], -1.0, 1.0))
    a = np.arctan2(-rot[1, 2], rot[2, 2])
    c = np.arctan2(-rot[0, 1], rot[0, 0])
    return np.array([a, b, c])


def pen_goal_state(inner) -> None:
    """Pen back at its start position in the palm, turned to this episode's target orientation."""
    model, qpos = inner.model, inner.data.qpos
    obj_id = inner.obj_body_id
    # Rest orientation of the pen body (its XML euler) and the target body's world orientation.
    rest = np.zeros(9)
    mujoco.mju_quat2Mat(rest, model.body_quat[obj_id])
    target = np.zeros(9)
    mujoco.mju_quat2Mat(target, model.body_quat[inner.target_obj_body_id])
    rel = rest.reshape(3, 3).T @ target.reshape(3, 3)
    for name in ("OBJTx", "OBJTy", "OBJTz"):
        qpos[qpos_address(model, name)] = 0.0
    for name, angle in zip(("OBJRx", "OBJRy", "OBJRz"), _intrinsic_xyz_angles(rel)):
        qpos[qpos_address(model, name)] = angle


@dataclass(frozen=True)
class TaskSpec:
    """The simulator side of a task; episode length, sizes and description come from the task table."""

    name: str
    sim_class: type
    proprioception: Callable
    progress: Callable
    success: Callable
    goal_state: Callable
    # Model fields randomised at reset (they live in the model, not in qpos): saved with the sim state.
    randomised: tuple[tuple[str, str], ...]  # (model attribute, body name)

    @property
    def info(self) -> TaskInfo:
        return TASK_TABLE[self.name]

    @property
    def episode_length(self) -> int:
        return self.info.episode_length

    @property
    def state_dim(self) -> int:
        return self.info.state_dim

    @property
    def description(self) -> str:
        return self.info.description


TASKS: dict[str, TaskSpec] = {
    "door": TaskSpec("door", AdroitHandDoorEnv, door_proprio, door_progress, door_success, door_goal_state,
                     (("body_pos", "frame"),)),
    "hammer": TaskSpec("hammer", AdroitHandHammerEnv, hammer_proprio, hammer_progress, hammer_success,
                       hammer_goal_state, (("body_pos", "nail_board"),)),
    "pen": TaskSpec("pen", AdroitHandPenEnv, pen_proprio, pen_progress, pen_success, pen_goal_state,
                    (("body_quat", "target"),)),
}

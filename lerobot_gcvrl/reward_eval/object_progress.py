"""Object-progress videos: unlabelled training videos for the goal-image reward, made with the env from the demos.

Why: trained on the 5 demos alone, phi(s) mostly encodes the hand, which is where the frames differ most; the
object (door, nail, pen) is a few dozen pixels at 64 px, and on hammer and pen V(s; g) ends up tracking the hand,
not the task (results/rewards/). VIP learns "distance in phi = time to the goal" from its videos, so a video in
which only the object's state says how far the goal is teaches phi to measure the object and ignore the rest.

`object_progress_episode` makes one such video on an env seed: the episode's object moves monotonically, at a
random speed profile, from a random fraction of the way (0 = the reset state) to this episode's goal state,
while in every frame the hand (and on hammer the hammer) is re-drawn, with probability `redraw`, from a random
frame of the demos: its pose carries no information about time. The last frame is the episode's goal state
with a demo hand.

Privileged simulator information it uses (declared in the README): the demos' recorded simulator states
(`sim_state`: hand and hammer joints), writing the object's joints (door hinge and latch, nail slide, pen
orientation) and the episode's goal state (the same one the env renders as its goal image).
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_gcvrl.envs.tasks import SUCCESS_THRESHOLDS, _intrinsic_xyz_angles, qpos_address
from lerobot_gcvrl.features import SIM_STATE_KEY
from lerobot_gcvrl.reward_eval.reward_quality import Clip

PEN_ROT = ("OBJRx", "OBJRy", "OBJRz")  # the pen's orientation joints: its progress (all else is drawn from demos)


def demo_qpos(dataset, env) -> np.ndarray:
    """qpos of every frame of a demo LeRobotDataset (its `sim_state` column), as an (N, nq) array."""
    table = dataset.hf_dataset.with_format(None)
    if SIM_STATE_KEY not in table.column_names:
        raise ValueError(f"{dataset.repo_id} has no sim_state column: object-progress videos need the demos' states.")
    states = np.asarray(table[SIM_STATE_KEY], dtype=np.float64)
    if states.shape[1] != env.sim_state_size:
        raise ValueError(f"{dataset.repo_id}: sim_state has {states.shape[1]} values, the {env.task} env "
                         f"{env.sim_state_size}: the dataset was recorded for another task.")
    # mjSTATE_INTEGRATION starts with time, then qpos.
    return states[:, 1 : 1 + env.model.nq].copy()


def _progress_schedule(rng: np.random.Generator, length: int, start: float) -> np.ndarray:
    """Strictly increasing fractions start .. 1 over `length` frames, with a random speed profile."""
    speed = rng.gamma(shape=1.0, scale=1.0, size=length - 1) + 0.05
    u = np.concatenate([[0.0], np.cumsum(speed)]) / speed.sum()
    return start + (1.0 - start) * u


def _slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    dot = float(np.dot(q0, q1))
    if dot < 0.0:  # shorter arc
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + u * (q1 - q0)
    else:
        theta = np.arccos(dot)
        q = (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / np.sin(theta)
    return q / np.linalg.norm(q)


def _euler_to_quat(angles: np.ndarray) -> np.ndarray:
    """Quaternion of Rx(a) @ Ry(b) @ Rz(c) (the order of the pen's OBJRx, OBJRy, OBJRz hinges)."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for axis, angle in zip(np.eye(3), angles):
        step = np.zeros(4)
        mujoco.mju_axisAngle2Quat(step, axis, float(angle))
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, q, step)
        q = out
    return q


def _quat_to_euler(q: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, q)
    return _intrinsic_xyz_angles(mat.reshape(3, 3))


def _object_setter(env, rng: np.random.Generator):
    """(set_object(qpos, u), names of the object's qpos indices) for the env's task at its current episode."""
    model, data = env.model, env.data
    if env.task == "door":
        hinge, latch = qpos_address(model, "door_hinge"), qpos_address(model, "latch")

        def set_door(q, u):
            q[latch] = 1.0 * min(1.0, u / 0.2)  # the latch turns first, then the door swings to the goal's 1.57
            q[hinge] = 1.57 * float(np.clip((u - 0.2) / 0.8, 0.0, 1.0))

        return set_door, [hinge, latch]
    if env.task == "hammer":
        nail = qpos_address(model, "nail_dir")

        def set_nail(q, u):
            q[nail] = 0.09 * u  # 0 at reset, 0.09 m = driven home (the goal state)

        return set_nail, [nail]
    if env.task == "pen":
        rot = [qpos_address(model, n) for n in PEN_ROT]
        with env._goal_state():  # this episode's target orientation, as the goal image shows it
            goal_q = _euler_to_quat(data.qpos[rot].copy())
        # Start at the reset orientation or at a random one (the pen's orientation space, not just the demos').
        start = np.zeros(3) if rng.random() < 0.5 else rng.uniform(-np.pi, np.pi, 3) * np.array([1.0, 0.5, 1.0])
        start_q = _euler_to_quat(start)

        def set_pen(q, u):
            q[rot] = _quat_to_euler(_slerp(start_q, goal_q, u))

        return set_pen, rot
    raise ValueError(f"No object-progress videos for task {env.task!r}.")


def object_progress_qpos(env, poses: np.ndarray, seed: int, length: int | None = None, redraw: float = 0.5,
                         max_start: float = 0.6) -> np.ndarray:
    """The (length, nq) qpos of one object-progress video on env seed `seed`; leaves the env reset on that seed.

    env: GoalImageAdroitEnv; poses: (N, nq) demo qpos (`demo_qpos`) of the same task; redraw: per-frame
    probability of a new demo pose; max_start: half the videos start at the reset state, the others at a
    fraction U(0, max_start) of the way."""
    if poses.ndim != 2 or poses.shape[1] != env.model.nq:
        raise ValueError(f"poses must be (N, {env.model.nq}) qpos of the {env.task} task, got {poses.shape}.")
    if not 0.0 <= redraw <= 1.0 or not 0.0 <= max_start < 1.0:
        raise ValueError(f"redraw must be in [0, 1] and max_start in [0, 1), got {redraw}, {max_start}.")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    length = length or env.episode_length
    if length < 2:
        raise ValueError(f"length must be >= 2, got {length}.")
    set_object, object_idx = _object_setter(env, rng)
    pose_idx = np.setdiff1d(np.arange(env.model.nq), object_idx)
    start = 0.0 if rng.random() < 0.5 else rng.uniform(0.0, max_start)
    schedule = _progress_schedule(rng, length, start)
    pose = poses[rng.integers(len(poses))]
    out = np.empty((length, env.model.nq))
    for k, u in enumerate(schedule):
        if rng.random() < redraw:
            pose = poses[rng.integers(len(poses))]
        q = env.data.qpos.copy()
        q[pose_idx] = pose[pose_idx]
        set_object(q, float(u))
        out[k] = q
    return out


def object_progress_episode(env, poses: np.ndarray, seed: int, length: int | None = None, redraw: float = 0.5,
                            max_start: float = 0.6) -> Clip:
    """One object-progress video (see the module docstring and `object_progress_qpos`), rendered by the env's
    camera at its image size, with the episode's goal image and per-frame success."""
    qpos = object_progress_qpos(env, poses, seed, length, redraw, max_start)
    goal = env.goal_image.copy()
    model, data = env.model, env.data
    thresholds = SUCCESS_THRESHOLDS[env.success_threshold]
    saved = env.get_sim_state()
    frames, success = [], []
    try:
        for q in qpos:
            data.qpos[:] = q
            data.qvel[:] = 0.0
            mujoco.mj_forward(model, data)
            frames.append(env.camera_frame())
            success.append(env.spec_task.success(env.task_progress(), thresholds))
    finally:
        env.set_sim_state(saved)
    return Clip(np.stack(frames), goal, np.array(success), source=f"object-progress-{env.task}-seed{seed}")

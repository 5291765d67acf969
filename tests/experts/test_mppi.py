"""MPPI expert: planning rewards (door sign fix), state hygiene, determinism; a full door episode when slow."""

from __future__ import annotations

import os

import lerobot_gcvrl  # noqa: F401,I001  (GL backend before mujoco: keep first)
import mujoco
import numpy as np
import pytest
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.experts import MPPIConfig, MPPIExpert
from lerobot_gcvrl.experts.costs import PEN_COST_DEFAULTS, PLANNING_REWARDS, pen_dropped, slerp_toward

os.environ.setdefault("OMP_NUM_THREADS", "1")
TINY = {"num_samples": 4, "horizon": 3}


@pytest.fixture(scope="module", params=["door", "hammer", "pen"])
def env(request):
    e = GoalImageAdroitEnv(task=request.param, image_size=16)
    yield e
    e.close()


def test_door_planning_reward_fixes_palm_sign():
    env = GoalImageAdroitEnv(task="door", image_size=16)
    env.reset(seed=0)
    reward = PLANNING_REWARDS["door"](env.model)
    sites = [mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("S_grasp", "S_handle")]
    for _ in range(3):
        _, gym_r, *_ = env.sim.step(env.action_space.sample())
        dist = np.linalg.norm(env.data.site_xpos[sites[0]] - env.data.site_xpos[sites[1]])
        # gymnasium-robotics 1.4.2 adds +0.1 * dist, we subtract it: the difference is exactly 0.2 * dist.
        assert gym_r - reward(env.data) == pytest.approx(0.2 * dist, abs=1e-9)
    env.close()


def test_act_leaves_env_state_untouched_and_is_deterministic(env):
    env.reset(seed=1)
    before = env.get_sim_state()
    expert = MPPIExpert(env.task, MPPIConfig.for_task(env.task, **TINY), seed=0)
    expert.reset(env, seed=0)
    a1 = expert.act(env)
    np.testing.assert_array_equal(env.get_sim_state(), before)
    assert a1.shape == env.action_space.shape and a1.dtype == np.float32 and np.all(np.abs(a1) <= 1.0)
    expert.reset(env, seed=0)
    np.testing.assert_array_equal(expert.act(env), a1)
    env.step(a1)


def test_planning_copy_carries_episode_randomisation(env):
    env.reset(seed=2)
    expert = MPPIExpert(env.task, MPPIConfig.for_task(env.task, **TINY))
    expert.reset(env)
    for attr in ("body_pos", "body_quat"):
        np.testing.assert_array_equal(getattr(expert._model, attr), getattr(env.model, attr))
    assert expert._model.opt.noslip_iterations == 0 and env.model.opt.noslip_iterations > 0


def test_pen_drop_detector():
    """In the hand after reset: not dropped. Lowered by 0.2 m (to the table): dropped. min_z just above or below
    the pen's height decides, so the detector reads the pen's height and nothing else."""
    env = GoalImageAdroitEnv(task="pen", image_size=16)
    env.reset(seed=0)
    model, data = env.model, env.data
    assert not pen_dropped(model, data)
    pen = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "Object")
    height = float(data.xpos[pen][2])
    assert pen_dropped(model, data, min_z=height + 0.01) and not pen_dropped(model, data, min_z=height - 0.01)
    # The pen's slide joints live in its rotated body frame: move it along the one that points up in the world.
    joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ("OBJTx", "OBJTy", "OBJTz")]
    up = max(joints, key=lambda j: abs(data.xaxis[j][2]))
    data.qpos[int(model.jnt_qposadr[up])] -= 0.2 * np.sign(data.xaxis[up][2])
    mujoco.mj_forward(model, data)
    assert data.xpos[pen][2] == pytest.approx(height - 0.2, abs=1e-3)
    assert pen_dropped(model, data)
    env.close()


def _pen_sites(env):
    sid = lambda n: mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_SITE, n)  # noqa: E731
    return {n: sid(n) for n in ("eps_ball", "object_top", "object_bottom", "target_top", "target_bottom")}


def _probe_pen_reward(env, data):
    """The probe's pen planning reward, written out once more: the default weights must reproduce it."""
    s = _pen_sites(env)
    pos = data.xpos[env.sim.obj_body_id]
    dist = np.linalg.norm(pos - data.site_xpos[s["eps_ball"]])
    a = data.site_xpos[s["object_top"]] - data.site_xpos[s["object_bottom"]]
    t = data.site_xpos[s["target_top"]] - data.site_xpos[s["target_bottom"]]
    dot = float(a @ t / (np.linalg.norm(a) * np.linalg.norm(t)))
    near = dist < 0.075
    r = -dist + dot + 10.0 * (near and dot > 0.9) + 50.0 * (near and dot > 0.95) - 5.0 * (pos[2] < 0.075)
    r += -10.0 * dist - 200.0 * max(dist - 0.06, 0.0) + dot
    return r - 0.2 * np.linalg.norm(data.qvel[-6:]) - 20.0 * (pos[2] < 0.15)


def test_pen_reward_weights():
    env = GoalImageAdroitEnv(task="pen", image_size=16)
    env.reset(seed=3)
    default = PLANNING_REWARDS["pen"](env.model)
    angle_only = PLANNING_REWARDS["pen"](env.model, dot=0.0, angle=2.0, vel=0.0, lin_vel=0.5)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        d = env.data
        assert default(d) == pytest.approx(_probe_pen_reward(env, d), abs=1e-9)
        dot = env.task_progress()["pen_orien"]
        lin = np.linalg.norm(d.qvel[-6:-3])
        expected = (_probe_pen_reward(env, d) - dot + 0.2 * np.linalg.norm(d.qvel[-6:])
                    - 2.0 * np.arccos(np.clip(dot, -1, 1)) - 0.5 * lin)
        assert angle_only(d) == pytest.approx(expected, abs=1e-6)
    with pytest.raises(ValueError, match="Unknown pen cost weights"):
        PLANNING_REWARDS["pen"](env.model, dots=1.0)
    with pytest.raises(ValueError, match="only defined for the pen"):
        MPPIExpert("door", MPPIConfig(cost={"angle": 1.0}))
    pen = MPPIConfig.for_task("pen")
    assert set(pen.cost) <= set(PEN_COST_DEFAULTS) and pen.cost["angle"] > 0
    pen.cost["angle"] = -1.0  # a copy: the shared pen settings stay as they are
    assert MPPIConfig.for_task("pen").cost["angle"] > 0
    assert MPPIConfig.for_task("pen", cost={}).cost == {} and MPPIConfig.for_task("door").cost == {}
    env.close()


def test_slerp_toward():
    u, v = np.array([1.0, 0.0, 0.0]), np.array([-0.5, 0.3, 0.8]) / np.linalg.norm([-0.5, 0.3, 0.8])
    g = slerp_toward(u, v, np.radians(30))
    total = np.degrees(np.arccos(u @ v))
    assert np.linalg.norm(g) == pytest.approx(1.0)
    assert np.degrees(np.arccos(g @ u)) == pytest.approx(30.0)
    assert np.degrees(np.arccos(np.clip(g @ v, -1, 1))) == pytest.approx(total - 30.0)  # on the great circle
    np.testing.assert_array_equal(slerp_toward(u, v, np.radians(total + 1)), v)  # closer than the step: v itself
    g = slerp_toward(u, -u, np.radians(90))  # antiparallel: some perpendicular axis
    assert abs(g @ u) < 1e-9 and np.linalg.norm(g) == pytest.approx(1.0)


def test_pen_waypoint_subgoal():
    env = GoalImageAdroitEnv(task="pen", image_size=16)
    env.reset(seed=3)  # a target 120 degrees away
    reward = PLANNING_REWARDS["pen"](env.model, waypoint_deg=40.0)
    reward.plan_start(env.data)
    axis, target = reward.axes(env.data)
    assert np.degrees(np.arccos(reward.subgoal @ axis)) == pytest.approx(40.0)
    assert reward.subgoal @ target > axis @ target
    plain = PLANNING_REWARDS["pen"](env.model)
    plain.plan_start(env.data)
    assert plain.subgoal is None
    # The sub-goal only replaces the shaping's dot: the difference is dot(axis, subgoal) - dot(axis, target).
    assert reward(env.data) - plain(env.data) == pytest.approx(reward.subgoal @ axis - target @ axis, abs=1e-9)
    env.close()


def test_bad_settings_and_task():
    with pytest.raises(ValueError):
        MPPIExpert("relocate")
    with pytest.raises(ValueError):
        MPPIExpert("door", MPPIConfig(num_knots=1))
    env = GoalImageAdroitEnv(task="door", image_size=16)
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        MPPIExpert("door").act(env)
    env.close()


@pytest.mark.slow
def test_expert_opens_the_door():
    """The expert is a sampler, not a controller: on door it solves about 3 episodes in 5 (seeds 0-4: 3/5 with
    mujoco 4.1.0, seeds 1 and 2 failing; 3/5 with 4.2.0, seeds 0 and 1 failing; 2026-12-23), and which seeds fail
    moves with the simulator's rounding. `record_demos` keeps the successful seeds, so the user-level claim is
    that the seeds from 0 yield a success soon: the first of seeds 0-4 that opens the door and keeps it open."""
    env = GoalImageAdroitEnv(task="door", image_size=16)
    outcomes = []
    for seed in range(5):
        env.reset(seed=seed)
        expert = MPPIExpert("door", MPPIConfig.for_task("door"), seed=seed)
        expert.reset(env, seed=seed)
        for _ in range(env.episode_length):
            *_, info = env.step(expert.act(env))
        outcomes.append((seed, bool(info["success_sticky"] and info["is_success"])))
        if outcomes[-1][1]:
            break
    env.close()
    assert outcomes[-1][1], f"the expert opened the door on none of seeds 0-4: {outcomes}"

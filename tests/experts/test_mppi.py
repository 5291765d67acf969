"""MPPI expert: planning rewards (door sign fix), state hygiene, determinism; a full door episode when slow."""

from __future__ import annotations

import os

import lerobot_gcvrl  # noqa: F401,I001  (GL backend before mujoco: keep first)
import mujoco
import numpy as np
import pytest
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.experts import MPPIConfig, MPPIExpert
from lerobot_gcvrl.experts.costs import PLANNING_REWARDS, pen_dropped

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
    env = GoalImageAdroitEnv(task="door", image_size=16)
    env.reset(seed=0)
    expert = MPPIExpert("door", MPPIConfig.for_task("door"), seed=0)
    expert.reset(env, seed=0)
    sticky = False
    for _ in range(env.episode_length):
        *_, info = env.step(expert.act(env))
        sticky = info["success_sticky"]
    assert sticky and info["is_success"]
    env.close()

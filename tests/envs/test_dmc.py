"""The `dmc` env type: DMControl tasks from state as TD-MPC runs them (spec, seeding, reward, bad names)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import lerobot_gcvrl  # noqa: F401  (registers the env type and the gym id)
from lerobot_gcvrl.envs.configs import DMCEnvConfig

pytest.importorskip("dm_control", reason="dm-control is the optional `dmc` extra (make setup installs it)")


def make(task: str, **kwargs):
    cfg = DMCEnvConfig(task=task, **kwargs)
    return cfg, gym.make(cfg.gym_id, disable_env_checker=True, **cfg.gym_kwargs)


@pytest.mark.parametrize("task, repeat, length, state_dim, action_dim",
                         [("cartpole-swingup", 8, 125, 5, 1), ("reacher-easy", 4, 250, 6, 2),
                          ("walker-walk", 2, 500, 24, 6), ("cup-catch", 4, 250, 8, 2)])
def test_spec_follows_tdmpc(task, repeat, length, state_dim, action_dim):
    cfg, env = make(task)
    assert (cfg.action_repeat, cfg.episode_length) == (repeat, length)
    assert cfg.features["agent_pos"].shape == (state_dim,) and cfg.features["action"].shape == (action_dim,)
    assert cfg.features_map == {"action": "action", "agent_pos": "observation.state"}
    obs, info = env.reset(seed=0)
    assert set(obs) == {"agent_pos"} and obs["agent_pos"].dtype == np.float32 and obs["agent_pos"].shape == (state_dim,)
    assert env.action_space.shape == (action_dim,) and env.action_space.low.min() == -1 and info["is_success"] is False
    env.close()


def test_seeding_gives_the_same_episode():
    _, env = make("cartpole-swingup")
    a = env.reset(seed=7)[0]["agent_pos"]
    b = env.reset(seed=8)[0]["agent_pos"]
    c = env.reset(seed=7)[0]["agent_pos"]
    assert np.array_equal(a, c) and not np.array_equal(a, b)
    env.close()


def test_reward_is_the_suite_reward_summed_over_the_repeat_and_the_episode_has_1000_control_steps():
    from dm_control import suite

    _, env = make("cartpole-swingup")
    raw = suite.load("cartpole", "swingup", task_kwargs={"random": 0})
    env.reset(seed=3)
    raw.task.random.seed(3)
    raw.reset()
    rng = np.random.default_rng(0)
    total, steps, done = 0.0, 0, False
    while not done:
        action = rng.uniform(-1, 1, 1).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        expected = sum(raw.step(action.astype(np.float64)).reward for _ in range(8))
        assert reward == pytest.approx(expected, abs=1e-9) and info["dense_reward"] == reward
        assert not terminated
        total, steps, done = total + reward, steps + 1, truncated
    assert steps == 125 and raw.step(np.zeros(1)).first()  # the suite's episode ended with ours: it restarts
    assert 0 < total < 1000
    env.close()


@pytest.mark.parametrize("task, message", [("cartpole-nope", "Unknown DMC task 'cartpole-nope'"),
                                           ("cartpole", "must be 'domain-task'")])
def test_bad_task_names_get_one_clear_error(task, message):
    with pytest.raises(ValueError, match=message):
        DMCEnvConfig(task=task)


def test_lerobot_env_factory_makes_it():
    """What lerobot-eval does: EnvConfig.create_envs -> a vector env of DMCStateEnv."""
    cfg = DMCEnvConfig(task="reacher-easy")
    envs = cfg.create_envs(n_envs=1, use_async_envs=False)
    vec = next(iter(next(iter(envs.values())).values()))
    obs, _ = vec.reset(seed=[0])
    assert obs["agent_pos"].shape == (1, 6)
    assert vec.call("task_description")[0].startswith("DeepMind Control Suite reacher easy")
    vec.close()

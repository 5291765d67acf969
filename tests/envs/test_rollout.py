"""The shared episode loop (`envs.rollout.rollout`) on the real door env: what it keeps under each option, when it
stops, the order of reset / on_step / act, and the dataset form of an episode."""

from __future__ import annotations

import numpy as np
import pytest

import lerobot_gcvrl  # noqa: F401  (MUJOCO_GL before mujoco)
from lerobot_gcvrl.envs.rollout import Episode, Keep, Timer, rollout
from lerobot_gcvrl.video import side_by_side

SIZE, LENGTH, SEED = 32, 4, 3


@pytest.fixture(scope="module")
def env():
    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv

    env = GoalImageAdroitEnv(task="door", image_size=SIZE, episode_length=LENGTH)
    yield env
    env.close()


class Actor:
    """Seeded random actions; records the env's step count at reset() and at each call."""

    def __init__(self, env, seed: int = 0):
        self.env, self.rng, self.calls, self.resets = env, np.random.default_rng(seed), [], []

    def reset(self):
        self.resets.append(self.env._t)

    def __call__(self, obs):
        self.calls.append(self.env._t)
        return self.rng.uniform(-1, 1, self.env.action_space.shape).astype(np.float32)


def test_default_keeps_frames_states_and_the_step_results(env):
    actor = Actor(env)
    ep = rollout(env, actor, SEED)
    assert isinstance(ep, Episode) and len(ep) == LENGTH and ep.seed == SEED
    assert ep.frames.shape == (LENGTH + 1, SIZE, SIZE, 3) and ep.frames.dtype == np.uint8
    assert ep.states.shape == (LENGTH + 1, 30) and ep.actions.shape == (LENGTH, 28)
    assert ep.actions.dtype == np.float32 and ep.successes.dtype == bool
    np.testing.assert_array_equal(ep.sparse_rewards, ep.successes.astype(np.float32) - 1.0)
    np.testing.assert_array_equal(ep.frames[-1], env.camera_frame())  # o_T is the env's final state
    np.testing.assert_array_equal(ep.goal, env.goal_image)
    # Nothing else was kept.
    assert ep.sim_states is None and ep.video is None and ep.dense_rewards is None and ep.oracle_rewards is None
    assert ep.progress == {} and ep.extra == [] and not ep.stopped
    # The actor was reset once, right after env.reset (step 0), and acted once per step.
    assert actor.resets == [0] and actor.calls == list(range(LENGTH))


def test_same_seed_same_actions_same_episode(env):
    a, b = rollout(env, Actor(env, 1), SEED), rollout(env, Actor(env, 1), SEED)
    for k in ("frames", "states", "actions", "sparse_rewards", "successes"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    c = rollout(env, Actor(env, 1), SEED + 1)  # another seed: another door position
    assert not np.array_equal(a.frames[0], c.frames[0])


def test_everything_kept(env):
    keep = Keep(sim_states=True, video=True, diagnostics=True, extra=lambda e: e.task_progress()["door_hinge"])
    ep = rollout(env, Actor(env), SEED, keep=keep)
    assert ep.sim_states.shape == (LENGTH + 1, env.sim_state_size) and ep.sim_states.dtype == np.float64
    for t in range(LENGTH + 1):  # each sim state is the state its frame shows
        env.set_sim_state(ep.sim_states[t])
        np.testing.assert_array_equal(env.camera_frame(), ep.frames[t])
    # render_size == image_size: the video is the policy view beside the goal image.
    assert len(ep.video) == LENGTH + 1
    for frame, shown in zip(ep.frames, ep.video):
        np.testing.assert_array_equal(shown, side_by_side(frame, ep.goal))
    assert ep.dense_rewards.shape == ep.oracle_rewards.shape == (LENGTH,)
    assert np.all(np.isfinite(ep.dense_rewards)) and np.all(np.isfinite(ep.oracle_rewards))
    assert set(ep.progress) == {"door_hinge"} and ep.progress["door_hinge"].shape == (LENGTH,)
    # extra: once per observation, reset included; progress: once per step, so they agree from o_1 on.
    assert len(ep.extra) == LENGTH + 1
    np.testing.assert_allclose(ep.extra[1:], ep.progress["door_hinge"], rtol=1e-6)
    plain = rollout(env, Actor(env), SEED)
    np.testing.assert_array_equal(plain.frames, ep.frames)  # keeping more changes nothing


def test_keep_nothing_but_the_step_results(env):
    ep = rollout(env, Actor(env), SEED, keep=Keep(frames=False, states=False))
    assert ep.frames is None and ep.states is None and len(ep) == LENGTH
    assert ep.goal.shape == (SIZE, SIZE, 3)


def test_max_steps_and_stop(env):
    assert len(rollout(env, Actor(env), SEED, max_steps=2)) == 2
    empty = rollout(env, Actor(env), SEED, max_steps=0)
    assert len(empty) == 0 and empty.actions.shape == (0, 28) and empty.frames.shape == (1, SIZE, SIZE, 3)
    seen = []

    def stop(e, info):
        seen.append((e is env, e._t, set(info) >= {"is_success", "success_sticky", "door_hinge"}))
        return e._t == 2

    ep = rollout(env, Actor(env), SEED, stop=stop)
    assert len(ep) == 2 and ep.stopped and len(ep.frames) == 3
    assert seen == [(True, 1, True), (True, 2, True)]
    assert not rollout(env, Actor(env), SEED, stop=lambda e, info: False).stopped


def test_on_step_runs_before_each_action_and_timer_counts(env):
    actor, order, timer = Actor(env), [], Timer()
    ep = rollout(env, lambda obs: (order.append("act"), actor(obs))[1], SEED, timer=timer,
                 on_step=lambda: order.append("on_step"))
    assert order == ["on_step", "act"] * len(ep)
    assert set(timer.seconds) == {"act", "env"} and all(v >= 0 for v in timer.seconds.values())


def test_one_per_action_is_the_dataset_form(env):
    ep = rollout(env, Actor(env), SEED, keep=Keep(sim_states=True))
    ep.info = {"seed": SEED}
    demo = ep.one_per_action()
    assert len(demo.frames) == len(demo.states) == len(demo.sim_states) == len(demo) == LENGTH
    np.testing.assert_array_equal(demo.frames, ep.frames[:-1])
    np.testing.assert_array_equal(demo.sim_states, ep.sim_states[:-1])
    assert demo.actions is ep.actions and len(ep.frames) == LENGTH + 1  # the rollout's episode is unchanged
    s = demo.summary()
    assert s["seed"] == SEED and s["length"] == LENGTH and s["final_success"] == bool(ep.successes[-1])


def test_success_and_first_success():
    ep = Episode(frames=None, goal=np.zeros((2, 2, 3), np.uint8), actions=np.zeros((4, 1), np.float32),
                 sparse_rewards=np.array([-1, -1, 0, 0], np.float32), successes=np.array([0, 0, 1, 0], bool))
    assert ep.success and ep.first_success == 3 and ep.summary()["success_steps"] == 1
    ep.successes[:] = False
    assert not ep.success and ep.first_success is None

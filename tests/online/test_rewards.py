from types import SimpleNamespace

import numpy as np
import pytest

from lerobot_gcvrl.online.configuration import OnlineConfig
from lerobot_gcvrl.online.rewards import TransitionRewards


def _demo(oracle):
    oracle = np.asarray(oracle, np.float32)
    n = len(oracle)
    return SimpleNamespace(frames=np.zeros((n, 8, 8, 3), np.uint8), goal=np.zeros((8, 8, 3), np.uint8),
                           sparse_rewards=np.full(n, -1.0, np.float32), oracle_rewards=oracle)


def test_the_oracle_ceiling_reward_is_scaled_to_the_demos_range_like_vip():
    """Door's raw dense reward spans ~[-0.5, +20] per step: unscaled, Q grew to ~1000 in the first ceiling run."""
    cfg = OnlineConfig(oracle_dense_reward=True, use_vip_reward=False)
    rewards = TransitionRewards(cfg)
    assert rewards.needs_calibration
    demos = [_demo([-0.5, 2.0, 10.0]), _demo([-0.3, 19.5])]
    rewards.calibrate(demos)
    assert rewards.oracle_scale == pytest.approx(1 / 20.0) and not rewards.needs_calibration
    lab = rewards.label_demo(demos[1])
    np.testing.assert_allclose(lab.reward, np.array([-0.3, 19.5]) / 20.0 - 1.0, rtol=1e-6)  # + sparse (-1)
    # an explicit scale is used as given; no calibration, no demos needed
    fixed = TransitionRewards(OnlineConfig(oracle_dense_reward=True, use_vip_reward=False, oracle_scale=0.5))
    assert not fixed.needs_calibration
    np.testing.assert_allclose(fixed.label_demo(demos[1]).reward, [-1.15, 8.75], rtol=1e-6)


def test_automatic_scales_need_demos_and_explicit_scales_must_be_positive():
    rewards = TransitionRewards(OnlineConfig(oracle_dense_reward=True, use_vip_reward=False))
    with pytest.raises(ValueError, match="needs the demos"):
        rewards.calibrate([])
    with pytest.raises(ValueError, match="oracle_scale must be > 0"):
        OnlineConfig(oracle_dense_reward=True, use_vip_reward=False, oracle_scale=0.0)
    with pytest.raises(ValueError, match="vip_scale must be > 0"):
        OnlineConfig(vip_scale=-1.0)


def test_symlog_oracle_keeps_the_approach_shaping_visible_beside_the_success_bonuses():
    """Door's demo transitions: approach -0.6..0 per step, then bonuses up to +40. Linear scaling leaves the approach
    at ~1.5 % of the range (invisible beside the sparse -1); symlog keeps the order and lifts it to >= 10 %."""
    demos = [_demo([-0.6, -0.3, -0.05, 2.0, 20.0, 40.0])]
    linear = TransitionRewards(OnlineConfig(oracle_dense_reward=True, use_vip_reward=False, use_sparse_reward=False))
    symlog = TransitionRewards(OnlineConfig(oracle_dense_reward=True, use_vip_reward=False, use_sparse_reward=False,
                                            oracle_transform="symlog"))
    for rewards in (linear, symlog):
        rewards.calibrate(demos)
    r_lin, r_sym = linear.label_demo(demos[0]).reward, symlog.label_demo(demos[0]).reward
    assert np.all(np.diff(r_sym) > 0) and np.all(np.diff(r_lin) > 0)  # same order of transitions
    assert r_sym.max() - r_sym.min() == pytest.approx(1.0, rel=1e-5)  # still range 1 over the demos
    approach = lambda r: r[2] - r[0]  # noqa: E731  hand from far to at the handle
    assert approach(r_lin) < 0.015 and approach(r_sym) > 0.1
    np.testing.assert_allclose(r_sym[3], np.log1p(2.0) * symlog.oracle_scale, rtol=1e-5)


def test_unknown_oracle_transform_is_refused():
    with pytest.raises(ValueError, match="oracle_transform"):
        OnlineConfig(oracle_dense_reward=True, use_vip_reward=False, oracle_transform="log")

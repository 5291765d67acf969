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

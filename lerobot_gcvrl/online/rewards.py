"""Rewards of every transition, online and demo (Algorithm 1, "fill in reward"): r = w_vip r_vip + w_sparse r_sparse.

r_vip comes from the goal image and the VIP model (lerobot_gcvrl.rewards): V(s; g) = -||phi(s) - phi(g)||, in the
"value" (V(s_t+1; g)) or "delta" (V(s_t+1; g) - V(s_t; g)) form, times a scale. r_sparse is the env's MoDem reward
success - 1. Each episode is embedded in batches once, with its own goal image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_gcvrl.rewards.vip_model import load_vip_encoder
from lerobot_gcvrl.rewards.vip_reward import VIPReward


@dataclass
class LabelledRewards:
    reward: np.ndarray  # what the learner trains on
    vip: np.ndarray  # r_vip (scaled), 0 when VIP is off
    sparse: np.ndarray  # r_sparse


class TransitionRewards:
    def __init__(self, online_cfg, device: str = "cpu"):
        self.cfg = online_cfg
        self.vip = None
        self.scale = 1.0 if online_cfg.vip_scale is None else float(online_cfg.vip_scale)
        self.oracle_scale = 1.0 if online_cfg.oracle_scale is None else float(online_cfg.oracle_scale)
        self._calibrate_vip = online_cfg.use_vip_reward and online_cfg.vip_scale is None
        self._calibrate_oracle = online_cfg.oracle_dense_reward and online_cfg.oracle_scale is None
        if online_cfg.use_vip_reward:
            encoder = load_vip_encoder(online_cfg.vip_path, device=device)
            self.vip = VIPReward(encoder, mode=online_cfg.vip_mode, scale=1.0,
                                 batch_size=online_cfg.vip_batch_size, layout="NHWC")

    @property
    def needs_calibration(self) -> bool:
        return self._calibrate_vip or self._calibrate_oracle

    def calibrate(self, demos) -> float:
        """Automatic scales: VIP 1 / (range of V(s; g) over the demo frames, each with its own goal); the oracle
        diagnostic 1 / (range of its reward over the demo transitions). Returns the VIP scale."""
        if self.needs_calibration and not demos:
            raise ValueError("The automatic reward scale needs the demos (online.dataset): none were loaded. Give "
                             "online.vip_scale / online.oracle_scale explicitly.")
        if self._calibrate_vip:
            self.scale = _inverse_spread(np.concatenate([self.vip.values(d.frames, d.goal) for d in demos]))
            self._calibrate_vip = False
        if self._calibrate_oracle:
            self.oracle_scale = _inverse_spread(np.concatenate([self._transform(d.oracle_rewards) for d in demos]))
            self._calibrate_oracle = False
        return self.scale

    def _transform(self, oracle) -> np.ndarray:
        """The oracle reward as the learner gets it before its scale (online.oracle_transform)."""
        oracle = np.asarray(oracle, np.float32)
        if self.cfg.oracle_transform == "symlog":
            return np.sign(oracle) * np.log1p(np.abs(oracle))
        return oracle

    def vip_rewards(self, frames: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Scaled r_vip of the T transitions of an episode observed as frames o_0 .. o_T (T+1, H, W, 3)."""
        if self.vip is None:
            return np.zeros(max(len(frames) - 1, 0), np.float32)
        return (self.vip.episode_rewards(frames, goal) * self.scale).astype(np.float32)

    def label(self, frames: np.ndarray | None, goal: np.ndarray | None, sparse: np.ndarray,
              oracle: np.ndarray | None = None) -> LabelledRewards:
        """`sparse`: the env's own reward of each transition (Adroit: success - 1; a DMControl task: its dense reward).
        `oracle`: the corrected dense reward of each transition (env info["oracle_reward"]), used only by the
        oracle_dense_reward diagnostic. frames/goal None: a state-only env (no VIP reward possible)."""
        sparse = np.asarray(sparse, np.float32)
        if frames is None:
            if self.vip is not None:
                raise ValueError("The VIP reward needs camera frames; this env gives none (online.use_vip_reward).")
            vip = np.zeros_like(sparse)
        elif len(frames) != len(sparse) + 1:
            raise ValueError(f"{len(sparse)} transitions need {len(sparse) + 1} frames, got {len(frames)}.")
        else:
            vip = self.vip_rewards(frames, goal)
        reward = np.zeros_like(sparse)
        if self.cfg.use_vip_reward:
            reward += self.cfg.vip_weight * vip
        if self.cfg.use_sparse_reward:
            reward += self.cfg.sparse_weight * sparse
        if self.cfg.oracle_dense_reward:
            if oracle is None or len(oracle) != len(sparse) or not np.all(np.isfinite(oracle)):
                raise ValueError("oracle_dense_reward needs the env's finite oracle reward of every transition (demos: "
                                 "a dataset with sim states).")
            reward += self.oracle_scale * self._transform(oracle)
        return LabelledRewards(reward.astype(np.float32), vip, sparse)

    def label_demo(self, demo) -> LabelledRewards:
        """A demo stores o_0 .. o_{T-1}: its last transition reuses o_{T-1} as the next frame."""
        frames = np.concatenate([demo.frames, demo.frames[-1:]])
        return self.label(frames, demo.goal, demo.sparse_rewards, demo.oracle_rewards)


def _inverse_spread(values: np.ndarray) -> float:
    spread = float(values.max() - values.min())
    return 1.0 / spread if spread > 1e-8 else 1.0

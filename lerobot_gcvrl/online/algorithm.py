"""The TD-MPC update as a LeRobot `RLAlgorithm`, so LeRobot's `RLTrainer` + our `BalancedMixer` drive training.

One `update` = one gradient step: draw a batch of windows, run LeRobot's policy preprocessor on it (as lerobot-train
does), policy.forward (Eq. 2 or the BC loss, by the policy's phase), clip, step, EMA (policy.update()).
LeRobot's `make_algorithm` factory only knows "sac", so the loop builds this class directly.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import torch
from lerobot.rl import RLAlgorithm, RLAlgorithmConfig
from lerobot.rl.algorithms.configs import TrainingStats


@RLAlgorithmConfig.register_subclass("gcvrl_tdmpc")
@dataclass
class TDMPCAlgorithmConfig(RLAlgorithmConfig):
    grad_clip_norm: float = 10.0

    @classmethod
    def from_policy_config(cls, policy_cfg) -> "TDMPCAlgorithmConfig":
        return cls(grad_clip_norm=policy_cfg.optimizer_grad_clip_norm)


class TDMPCAlgorithm(RLAlgorithm):
    config_class = TDMPCAlgorithmConfig
    name = "gcvrl_tdmpc"

    def __init__(self, policy, optimizer: torch.optim.Optimizer, config: TDMPCAlgorithmConfig,
                 preprocessor=None, scheduler=None):
        self.policy, self.optimizer, self.config = policy, optimizer, config
        self.preprocessor, self.scheduler = preprocessor, scheduler
        self.optimization_step = 0

    def make_optimizers_and_scheduler(self) -> dict[str, torch.optim.Optimizer]:
        return {"model": self.optimizer}  # built by LeRobot's make_optimizer_and_scheduler from the policy preset

    def get_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"model": self.optimizer}

    def update(self, batch_iterator: Iterator[dict]) -> TrainingStats:
        batch = next(batch_iterator)
        batch.pop("is_demo", None)
        if self.preprocessor is not None:
            batch = self.preprocessor(batch)
        self.policy.train()
        loss, info = self.policy.forward(batch)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.policy.get_optim_params(), self.config.grad_clip_norm)
        self.optimizer.step()
        if self.scheduler is not None:
            self.scheduler.step()
        self.policy.update()  # EMA target (tau every update_freq steps)
        self.optimization_step += 1
        return TrainingStats(losses=info, grad_norms={"model": float(grad_norm)})

    def load_weights(self, weights, device="cpu") -> None:
        self.policy.load_state_dict(weights)

    def get_weights(self):
        return self.policy.state_dict()

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {}  # everything trainable lives in the policy (target networks included)

    def load_state_dict(self, state_dict, device="cpu") -> None:
        return None

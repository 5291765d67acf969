"""The TD-MPC update as a LeRobot `RLAlgorithm`, so LeRobot's `RLTrainer` + our `BalancedMixer` drive training.

One `update` = one gradient step: draw a batch of windows, run LeRobot's policy preprocessor on it (as lerobot-train
does), policy.forward (Eq. 2 or the BC loss, by the policy's phase), clip, step, EMA (policy.update()). With
prioritized replay, the windows' importance weights go to the loss and their new priorities back to the mixer.
LeRobot's `make_algorithm` factory only knows "sac", so the loop builds this class directly.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import torch
from lerobot.rl import RLAlgorithm, RLAlgorithmConfig
from lerobot.rl.algorithms.configs import TrainingStats

from lerobot_gcvrl.errors import NonFiniteLossError  # noqa: F401  (raised here, caught by CLIs)
from lerobot_gcvrl.features import INDEX_KEY, PER_WEIGHT_KEY


@RLAlgorithmConfig.register_subclass("gcvrl_tdmpc")
@dataclass
class TDMPCAlgorithmConfig(RLAlgorithmConfig):
    # No default of its own: the policy's optimizer_grad_clip_norm is the one setting (it also fills the optimizer
    # preset's grad_clip_norm, which lerobot-train clips with).
    grad_clip_norm: float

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
        # Where new replay priorities go (the mixer's update_priorities), set by the loop under prioritized replay.
        self.priority_sink = None

    def make_optimizers_and_scheduler(self) -> dict[str, torch.optim.Optimizer]:
        return {"model": self.optimizer}  # built by LeRobot's make_optimizer_and_scheduler from the policy preset

    def get_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"model": self.optimizer}

    def update(self, batch_iterator: Iterator[dict]) -> TrainingStats:
        batch = next(batch_iterator)
        is_demo = batch.pop("is_demo", None)
        weight = batch.pop(PER_WEIGHT_KEY, None)  # kept away from the preprocessor; the loss reads it
        start_frames = batch.get(INDEX_KEY)
        if self.preprocessor is not None:
            batch = self.preprocessor(batch)
        if weight is not None:  # the preprocessor moved everything else to the policy's device
            batch[PER_WEIGHT_KEY] = weight.to(next(self.policy.parameters()).device)
        self.policy.train()
        cfg = self.policy.config
        defer_pi = bool(getattr(cfg, "separate_pi_update", False)) and getattr(cfg, "phase", None) == "tdmpc"
        # check_finite=False: the checks below say more (update number, phase, agent step)
        loss, info = self.policy.forward(batch, defer_pi=defer_pi, check_finite=False)
        bad = {k: float(v) for k, v in info.items() if not math.isfinite(float(v))}
        if bad or not torch.isfinite(loss.detach()).all():
            bad = bad or {"total": float(loss.detach())}
            self._diverged("non-finite loss " + ", ".join(f"{k}={v}" for k, v in bad.items()))
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.policy.get_optim_params(), self.config.grad_clip_norm)
        if not torch.isfinite(grad_norm):
            self._diverged(f"non-finite gradient norm {float(grad_norm)} (losses finite: "
                           f"{', '.join(f'{k}={v:.4g}' for k, v in info.items())})")
        self.optimizer.step()
        if defer_pi:  # TD-MPC's policy update: after the model's step, against the updated Q, its own clip
            pi_loss = self.policy.deferred_pi_loss()
            if not torch.isfinite(pi_loss.detach()):
                self._diverged(f"non-finite policy loss {float(pi_loss.detach())}")
            self.optimizer.zero_grad(set_to_none=True)
            pi_loss.backward()  # only pi's parameters get gradients: the step below moves only them
            torch.nn.utils.clip_grad_norm_(self.policy.model.pi_net.parameters(), self.config.grad_clip_norm)
            self.optimizer.step()
            info["pi"] = float(pi_loss.detach()) / cfg.pi_coef if cfg.pi_coef else 0.0
            info["total"] += float(pi_loss.detach())
        if self.scheduler is not None:
            self.scheduler.step()
        priority = getattr(self.policy, "td_priority", None)
        if self.priority_sink is not None and weight is not None and priority is not None:
            self.priority_sink(start_frames.numpy(), is_demo.numpy(), priority.float().cpu().numpy())
        self.policy.update()  # EMA target (tau every update_freq steps)
        self.optimization_step += 1
        return TrainingStats(losses=info, grad_norms={"model": float(grad_norm)})

    def _diverged(self, what: str) -> None:
        phase = getattr(self.policy.config, "phase", "?")
        raise NonFiniteLossError(
            f"Training diverged: {what} at gradient update {int(self.policy.num_updates) + 1} ({phase} phase, "
            f"around agent step {int(self.policy.training_step)}). Stopped before the optimizer step; no checkpoint "
            "is written from here on, so checkpoints/last is the last good one. Lower --policy.optimizer_lr (now "
            f"{self.optimizer.param_groups[0]['lr']:g}) or check the rewards and the inputs.")

    def load_weights(self, weights, device="cpu") -> None:
        self.policy.load_state_dict(weights)

    def get_weights(self):
        return self.policy.state_dict()

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {}  # everything trainable lives in the policy (target networks included)

    def load_state_dict(self, state_dict, device="cpu") -> None:
        return None

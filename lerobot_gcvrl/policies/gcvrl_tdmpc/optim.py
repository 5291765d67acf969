"""The policy's optimizer preset: LeRobot's Adam with torch's fused kernel.

torch.optim.Adam on CPU tensors defaults to its per-parameter loop; the fused kernel does the same update in one pass
(measured 15.7 -> 4.4 ms per step for this model's 1.65M parameters on one core, ~10 % of a CPU-config update).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from lerobot.optim.optimizers import AdamConfig, OptimizerConfig


@OptimizerConfig.register_subclass("gcvrl_adam")
@dataclass
class FusedAdamConfig(AdamConfig):
    fused: bool = True  # torch's fused Adam (CPU and CUDA); false = LeRobot's plain Adam

    def build(self, params) -> torch.optim.Optimizer:
        kwargs = asdict(self)
        kwargs.pop("grad_clip_norm")
        return torch.optim.Adam(params, **kwargs)

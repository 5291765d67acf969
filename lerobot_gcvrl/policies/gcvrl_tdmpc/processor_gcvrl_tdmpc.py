"""Pre/post processors of `gcvrl_tdmpc` (LeRobot's default pipeline, found by name by make_pre_post_processors).

pre: rename -> add batch dim -> device -> normalise (config.normalization_mapping: images, state and actions identity by
default: images are in [0, 1], actions already in [-1, 1]); post: unnormalise (identity) -> cpu.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig


def make_gcvrl_tdmpc_pre_post_processors(
    config: GCVRLTDMPCConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats)

"""LeRobot's own paths are guarded too: a NaN/inf loss in gcvrl_tdmpc's forward raises (lerobot-train's loop would
step on it and write non-finite checkpoints), and a checkpoint with non-finite weights is refused at load (what
lerobot-eval and lerobot-gcvrl-eval do), naming the file."""

from __future__ import annotations

import pytest
import torch

from lerobot_gcvrl.errors import DamagedCheckpointError, NonFiniteLossError
from tests.policies.test_tdmpc_options import batch_of, state_policy


def test_forward_refuses_a_non_finite_loss():
    policy = state_policy()
    batch = batch_of(policy)
    batch["action"][0, 0, 0] = float("nan")
    with pytest.raises(NonFiniteLossError, match="non-finite loss .* in the tdmpc phase at update 1"):
        policy.forward(batch)
    loss, _ = policy.forward(batch, check_finite=False)  # the online algorithm checks itself, naming more
    assert not torch.isfinite(loss)


def test_a_checkpoint_with_non_finite_weights_is_refused_at_load(tmp_path):
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    policy = state_policy()
    policy.save_pretrained(tmp_path / "good")
    assert GCVRLTDMPCPolicy.from_pretrained(tmp_path / "good") is not None
    with torch.no_grad():
        policy.model.dynamics[0].weight[0, 0] = float("inf")
    policy.save_pretrained(tmp_path / "bad")
    with pytest.raises(DamagedCheckpointError, match=r"model.safetensors: holds non-finite weights \(1 tensors, e.g. "
                                                     r"model.dynamics.0.weight\)"):
        GCVRLTDMPCPolicy.from_pretrained(tmp_path / "bad")

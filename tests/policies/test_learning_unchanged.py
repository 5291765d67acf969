"""Learning unchanged by the speed work: the first 100 update losses on fixed batches match those of commit 9d13b7e
(before the fused Adam, batched eval, ...) within bf16 tolerance. Reference: tests/policies/data/losses_9d13b7e.json,
made by tests/policies/reference_losses.py with that commit."""

import json
from pathlib import Path

import numpy as np

from lerobot_gcvrl.machine import has_amx
from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import bf16_runs_natively
from tests.policies.reference_losses import first_losses

REFERENCE = Path(__file__).parent / "data" / "losses_9d13b7e.json"


def test_first_100_update_losses_match_the_reference():
    ref = json.loads(REFERENCE.read_text())
    ours = first_losses(len(ref))
    for key in ("total", "consistency", "reward", "value"):
        a = np.array([r[key] for r in ref])
        b = np.array([r[key] for r in ours])
        # bf16 matmuls: ~3 significant digits per op; 100 Adam steps on the same batches stay within 2 % on the
        # reference's kind of CPU (AMX; measured 0.2 %). Other bf16 kernels round differently (max 3.2 % on an
        # AVX512-BF16 AMD EPYC, 2026-12-20), and without native bf16 the policy runs fp32 (precision.py) against this
        # bf16 reference, so bf16's own rounding shows in full (max 2.7 % on an AVX2-only AMD EPYC, 2026-12-17).
        rtol = 0.02 if bf16_runs_natively("cpu") and has_amx() else 0.05
        np.testing.assert_allclose(b, a, rtol=rtol, atol=1e-3, err_msg=key)
    # and learning happens in both (a frozen model would match a frozen reference too)
    for losses in (ref, ours):
        assert losses[-1]["consistency"] < 0.5 * losses[0]["consistency"]


def test_optimizer_fused_switches_between_the_fused_and_the_plain_adam():
    """--policy.optimizer_fused=false gives LeRobot's plain Adam, whose numbers runs before fused Adam have bit for bit
    (benchmarks/same_learning.py), with the same lr and gradient clip."""
    import torch

    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig

    params = [torch.nn.Parameter(torch.zeros(3))]
    for fused in (True, False):
        cfg = GCVRLTDMPCConfig(optimizer_fused=fused)
        preset = cfg.get_optimizer_preset()
        opt = preset.build(params)
        assert bool(opt.defaults["fused"]) is fused and opt.defaults["lr"] == cfg.optimizer_lr
        assert preset.grad_clip_norm == cfg.optimizer_grad_clip_norm

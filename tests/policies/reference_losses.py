"""The first 100 update losses of gcvrl_tdmpc at the CPU config on fixed batches: made once with an older commit
(tests/policies/data/losses_9d13b7e.json) and recomputed by test_learning_unchanged.py with this checkout.

    PYTHONPATH=<checkout of 9d13b7e> python tests/policies/reference_losses.py > tests/policies/data/losses_9d13b7e.json

Uses only APIs both versions have: the policy config, make_policy-free construction, forward, the optimizer preset.
"""

from __future__ import annotations

import dataclasses
import json

import torch

S, A, IMG, B, H, FS = 30, 28, 64, 16, 3, 2
CPU_CONFIG = dict(horizon=3, bf16_autocast=True, num_samples=128, num_elites=16, num_pi_trajs=8, iterations=4)


def make_policy():
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    # The reference ran R's and Q's last layers in bf16; since 2026-12-24 they run fp32 under bf16 autocast (a learning
    # change, results/fidelity#precision), so this compares the speed work with that switched back.
    names = {f.name for f in dataclasses.fields(GCVRLTDMPCConfig)}
    old_numerics = {"fp32_value_out": False} if "fp32_value_out" in names else {}
    cfg = GCVRLTDMPCConfig(device="cpu", push_to_hub=False, **CPU_CONFIG, **old_numerics, input_features={
        "observation.images.image": PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
        "observation.images.goal": PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
        "observation.state": PolicyFeature(FeatureType.STATE, (S,)),
    }, output_features={"action": PolicyFeature(FeatureType.ACTION, (A,))})
    policy = GCVRLTDMPCPolicy(cfg)
    policy.set_training_step(10**6)
    return policy


def batch(gen: torch.Generator) -> dict:
    t = FS + H
    return {
        "observation.images.image": torch.randint(0, 256, (B, t, 3, IMG, IMG), generator=gen).float() / 255,
        "observation.images.goal": torch.randint(0, 256, (B, t, 3, IMG, IMG), generator=gen).float() / 255,
        "observation.state": torch.randn(B, t, S, generator=gen),
        "action": torch.rand(B, H, A, generator=gen) * 2 - 1,
        "next.reward": -torch.rand(B, H, generator=gen),
        "action_is_pad": torch.zeros(B, H, dtype=torch.bool),
        "next.reward_is_pad": torch.zeros(B, H, dtype=torch.bool),
        "observation.images.image_is_pad": torch.zeros(B, t, dtype=torch.bool),
    }


def first_losses(n_updates: int = 100, seed: int = 0) -> list[dict[str, float]]:
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    policy = make_policy()
    cfg = policy.config
    try:  # the checkout's own optimizer preset, built as LeRobot builds it (without the pipeline checks)
        from lerobot_gcvrl.policies.gcvrl_tdmpc.optim import FusedAdamConfig as Preset
    except ImportError:
        from lerobot.optim.optimizers import AdamConfig as Preset
    opt = Preset(lr=cfg.optimizer_lr, grad_clip_norm=cfg.optimizer_grad_clip_norm).build(policy.get_optim_params())
    params = list(policy.get_optim_params())
    gen = torch.Generator().manual_seed(seed + 1)
    policy.train()
    out = []
    for _ in range(n_updates):
        loss, info = policy.forward(batch(gen))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, cfg.optimizer_grad_clip_norm)
        opt.step()
        policy.update()
        out.append({k: float(v) for k, v in info.items()})
    return out


if __name__ == "__main__":
    print(json.dumps(first_losses(), indent=0))

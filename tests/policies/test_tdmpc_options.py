"""The TD-MPC / MoDem update and acting details that the fidelity runs measure (configuration_gcvrl_tdmpc.py):
separate_pi_update, pi_straight_through, eval_action="elite", pi_value_every_iteration."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

import lerobot_gcvrl  # noqa: F401
from lerobot_gcvrl.online.algorithm import TDMPCAlgorithm, TDMPCAlgorithmConfig
from lerobot_gcvrl.online.buffer import SequenceBuffer
from lerobot_gcvrl.policies.gcvrl_tdmpc import losses
from lerobot_gcvrl.policies.gcvrl_tdmpc.planner import plan
from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import WorldModel

S, A = 5, 2


def state_policy(**kwargs):
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    cfg = GCVRLTDMPCConfig(device="cpu", push_to_hub=False, frame_stack=1, latent_dim=8, mlp_dim=32, enc_dim=16,
                           num_samples=32, num_elites=8, num_pi_trajs=4, iterations=3, horizon=3, **kwargs)
    cfg.input_features = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(S,))}
    cfg.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(A,))}
    torch.manual_seed(0)
    return GCVRLTDMPCPolicy(cfg)


def batch_of(policy, n=16, seed=0):
    rng = np.random.default_rng(seed)
    buf = SequenceBuffer(100, [], None, S, A)
    for _ in range(3):
        buf.add_episode({}, rng.normal(size=(20, S)).astype(np.float32), rng.uniform(-1, 1, (20, A)).astype(np.float32),
                        rng.uniform(0, 1, 20).astype(np.float32))
    return buf.sample(n, policy.config.window, rng, drop_n_last_frames=3)


def test_straight_through_clamp_keeps_the_values_and_passes_the_gradient():
    mu = torch.full((2000,), 0.98, requires_grad=True)
    grads, values = [], []
    for st in (False, True):
        torch.manual_seed(1)
        out = WorldModel.prior_noise(mu, 0.05, 0.3, straight_through=st)
        (g,) = torch.autograd.grad(out.sum(), mu)
        grads.append(g)
        values.append(out.detach())
    assert torch.equal(values[0], values[1]) and values[0].max() == 1.0
    clamped = values[0] == 1.0
    assert clamped.float().mean() > 0.2  # a fifth or more of the noisy actions leave [-1, 1]
    assert (grads[0][clamped] == 0).all() and (grads[1] == 1).all()


def test_elite_eval_action_is_an_elite_not_the_mean():
    policy = state_policy(eval_action="elite")
    z = torch.randn(3, 8)
    torch.manual_seed(2)
    a1, mean = plan(policy.model, z, policy.config, 3, 0.05)
    torch.manual_seed(2)
    a2, _ = plan(policy.model, z, policy.config, 3, 0.05)
    assert torch.equal(a1, a2)  # no exploration noise: the same draw gives the same action
    assert not torch.allclose(a1, mean[:, 0].clamp(-1, 1))
    policy.config.eval_action = "mean"
    torch.manual_seed(2)
    a3, mean3 = plan(policy.model, z, policy.config, 3, 0.05)
    assert torch.equal(a3, mean3[:, 0].clamp(-1, 1))


def test_pi_values_every_iteration_plan_the_same_without_pi_noise():
    """With no pi noise (min_std 0) re-estimating the prior trajectories' values each iteration gives the same values,
    so the same plan; the option changes only which noise their terminal Q sees."""
    policy = state_policy(min_std=0.0)
    with torch.no_grad():  # an untrained model values every sequence 0: give R and Q something to say
        for p in policy.model.parameters():
            p.add_(0.1 * torch.randn_like(p))
    z = torch.randn(2, 8)
    out = []
    for every in (False, True):
        policy.config.pi_value_every_iteration = every
        torch.manual_seed(3)
        out.append(plan(policy.model, z, policy.config, 3, 0.05))
    torch.testing.assert_close(out[0][1], out[1][1], rtol=1e-4, atol=1e-5)


def test_separate_pi_update_is_tdmpcs_two_optimizer_step():
    """One update with separate_pi_update equals, by hand: model loss -> clip over the model -> Adam step; then the
    policy loss on the same detached latents against the UPDATED Q -> clip over pi -> a second Adam's step."""
    policy = state_policy(separate_pi_update=True, optimizer_fused=False)
    reference = copy.deepcopy(policy)
    batch = batch_of(policy)

    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    algo = TDMPCAlgorithm(policy, optimizer, TDMPCAlgorithmConfig.from_policy_config(policy.config))
    torch.manual_seed(4)
    stats = algo.update(iter([dict(batch)]))

    model = reference.model
    pi_params = list(model.pi_net.parameters())
    other = [p for p in model.parameters() if all(p is not q for q in pi_params)]
    opt_model, opt_pi = torch.optim.Adam(other, lr=3e-4), torch.optim.Adam(pi_params, lr=3e-4)
    torch.manual_seed(4)
    loss, _ = reference.forward(dict(batch), defer_pi=True)
    loss.backward()
    assert all(p.grad is None for p in pi_params)  # the model loss never reaches pi
    torch.nn.utils.clip_grad_norm_(other, 10.0)
    opt_model.step()
    pi_loss = reference.deferred_pi_loss()
    pi_loss.backward()
    torch.nn.utils.clip_grad_norm_(pi_params, 10.0)
    opt_pi.step()

    for (name, a), b in zip(policy.model.named_parameters(), reference.model.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7, msg=name)
    assert stats.losses["pi"] == pytest.approx(float(pi_loss))


def test_combined_update_is_unchanged_by_the_split_of_the_policy_loss():
    """separate_pi_update off: the loss is model / H + pi, the policy loss against Q before the step (as before)."""
    policy = state_policy()
    batch = batch_of(policy)
    torch.manual_seed(5)
    loss, info = policy.forward(dict(batch))
    torch.manual_seed(5)
    model_only, _ = policy.forward(dict(batch), defer_pi=True)
    pi = policy.deferred_pi_loss()
    torch.testing.assert_close(loss, model_only + pi)
    assert info["pi"] == pytest.approx(float(pi))

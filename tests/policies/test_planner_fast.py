"""The planner's fast path (world_model.PlannerView: bf16 weights kept between plans, bf16 ELU by table) computes
exactly what the plain path computes: same actions, same means, bit for bit, for a fixed seed."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F  # noqa: N812
from tests.policies.conftest import GOAL_KEY, IMAGE_KEY, IMG, STATE_DIM, tiny_config

from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy
from lerobot_gcvrl.policies.gcvrl_tdmpc.planner import plan
from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import bf16_runs_natively
from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import PlannerView, elu_bf16, planner_view


class Plain:
    """The model behind a duck-typed wrapper: plan() then runs the model's own modules under autocast (the path
    before PlannerView)."""

    def __init__(self, model):
        self.m, self.action_dim = model, model.action_dim

    def next(self, z, a):
        return self.m.next(z, a)

    def pi(self, z, std=0.0, clip=0.3):
        return self.m.pi(z, std, clip)

    def Q(self, z, a):  # noqa: N802
        return self.m.Q(z, a)


# The fast path exists for bf16; a CPU without native bf16 runs the policy in fp32 and never takes it.
needs_bf16 = pytest.mark.skipif(not bf16_runs_natively("cpu"), reason="this CPU has no native bf16 (oneDNN)")


def _policy(seed: int = 0) -> GCVRLTDMPCPolicy:
    torch.manual_seed(seed)
    policy = GCVRLTDMPCPolicy(tiny_config(horizon=3, bf16_autocast=True, num_samples=64, num_elites=8,
                                          num_pi_trajs=4, iterations=3))
    policy.set_training_step(10**6)
    with torch.no_grad():  # zero-initialised heads would score every plan 0
        torch.nn.init.normal_(policy.model.reward[-1].weight, std=0.1)
        torch.nn.init.normal_(policy.model.q.w3, std=0.1)
    return policy.eval()


def _latents(policy, n_env: int = 3) -> torch.Tensor:
    g = torch.Generator().manual_seed(1)
    obs = {IMAGE_KEY: torch.rand(n_env, 3, IMG, IMG, generator=g),
           GOAL_KEY: torch.rand(n_env, 3, IMG, IMG, generator=g),
           "observation.state": torch.randn(n_env, STATE_DIM, generator=g)}
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        policy.reset()
        return policy._encode_single(obs)


def _plan(model, z, cfg, seed, explore, prev_mean=None, inference=False):
    torch.manual_seed(seed)
    with torch.inference_mode() if inference else torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        return plan(model, z, cfg, 3, 0.05, prev_mean=prev_mean, explore=explore)


def test_elu_table_is_f_elu_on_every_bf16_value():
    x = torch.arange(65536, dtype=torch.int32).to(torch.uint16).view(torch.bfloat16)
    ref, ours = F.elu(x), elu_bf16(x)
    nan = torch.isnan(x)
    assert torch.equal(ours[~nan], ref[~nan]) and torch.isnan(ours[nan]).all()
    # F.elu's scalar path (tails, non-contiguous inputs) gives the same values as its vector path
    y = torch.randn(7, 37).bfloat16() * 4
    for v in (y, y.t(), y[:, 1:4]):
        assert torch.equal(elu_bf16(v), F.elu(v))
    one_by_one = torch.cat([F.elu(x[i : i + 1]) for i in range(0, 65536, 7)])
    keep = ~torch.isnan(x[::7])
    assert torch.equal(one_by_one[keep], ref[::7][keep])


@needs_bf16
@pytest.mark.parametrize("explore", [False, True])
@pytest.mark.parametrize("inference", [False, True])
def test_fast_planner_actions_equal_the_plain_path(explore, inference):
    policy = _policy()
    z = _latents(policy)
    a_ref, m_ref = _plan(Plain(policy.model), z, policy.config, 5, explore, inference=inference)
    a, m = _plan(policy.model, z, policy.config, 5, explore, inference=inference)
    assert torch.equal(a, a_ref) and torch.equal(m, m_ref)
    # warm start from the previous mean
    a_ref, _ = _plan(Plain(policy.model), z, policy.config, 6, explore, prev_mean=m_ref, inference=inference)
    a, _ = _plan(policy.model, z, policy.config, 6, explore, prev_mean=m, inference=inference)
    assert torch.equal(a, a_ref)


@needs_bf16
def test_select_action_equals_the_plain_path():
    policy = _policy()
    g = torch.Generator().manual_seed(2)
    obs = {IMAGE_KEY: torch.rand(2, 3, IMG, IMG, generator=g), GOAL_KEY: torch.rand(2, 3, IMG, IMG, generator=g),
           "observation.state": torch.randn(2, STATE_DIM, generator=g)}
    import lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc as modeling

    def actions():
        policy.reset()
        torch.manual_seed(3)
        return [policy.select_action(dict(obs)) for _ in range(3)]

    fast = actions()
    real_plan = modeling.plan
    modeling.plan = lambda model, *args, **kw: real_plan(Plain(model), *args, **kw)
    try:
        plain = actions()
    finally:
        modeling.plan = real_plan
    assert all(torch.equal(a, b) for a, b in zip(fast, plain))


@needs_bf16
def test_view_is_kept_while_weights_stay_and_refreshed_when_they_change(tmp_path):
    policy = _policy()
    model, cfg = policy.model, policy.config
    z = _latents(policy)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        view = planner_view(model)
        assert isinstance(view, PlannerView) and planner_view(model) is view
    with torch.no_grad():
        assert planner_view(model) is model  # no autocast: the model itself (fp32)

    def same_as_plain():
        a_ref, m_ref = _plan(Plain(model), z, cfg, 7, True)
        a, m = _plan(model, z, cfg, 7, True)
        return torch.equal(a, a_ref) and torch.equal(m, m_ref)

    # an optimizer step (the policy's fused Adam preset) changes the weights in place
    opt = cfg.get_optimizer_preset().build(policy.get_optim_params())
    policy.train()
    loss = sum(p.square().sum() for p in model.parameters())
    loss.backward()
    opt.step()
    policy.eval()
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        assert planner_view(model) is not view
    assert same_as_plain()
    # load_state_dict of other weights
    other = _policy(seed=3)
    model.load_state_dict(other.model.state_dict())
    assert same_as_plain()
    # a hand-made in-place change of one weight
    with torch.no_grad():
        model.reward[0].weight.mul_(1.5)
    assert same_as_plain()

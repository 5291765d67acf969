"""BF16Rounding: bf16 autocast's rounding in fp32, for the bf16 A/B on CPUs without native bf16."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tests.policies.conftest import GOAL_KEY, IMAGE_KEY, IMG, STATE_DIM, tiny_config

from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy
from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import BF16Rounding


def _bf16_exact(x: torch.Tensor) -> bool:
    return torch.equal(x, x.bfloat16().float())


def _compare(fn, *args):
    """fn under torch's own bf16 autocast (emulated by PyTorch where the CPU lacks bf16: slow, same rounding) vs
    under BF16Rounding vs plain fp32."""
    with torch.autocast("cpu", dtype=torch.bfloat16):
        native = fn(*args).float()
    with BF16Rounding():
        emulated = fn(*args)
    return native, emulated, fn(*args)


def test_matmuls_and_convs_round_as_bf16_autocast_does():
    g = torch.Generator().manual_seed(0)
    cases = [
        (F.linear, torch.randn(64, 96, generator=g), torch.randn(48, 96, generator=g) / 10,
         torch.randn(48, generator=g)),
        (torch.baddbmm, torch.randn(3, 1, 16, generator=g), torch.randn(3, 32, 40, generator=g),
         torch.randn(3, 40, 16, generator=g) / 6),
        (lambda x, w: F.conv2d(x, w, stride=2), torch.rand(2, 3, 16, 16, generator=g),
         torch.randn(8, 3, 3, 3, generator=g)),
    ]
    for fn, *args in cases:
        native, emulated, fp32 = _compare(fn, *args)
        assert emulated.dtype == torch.float32 and _bf16_exact(emulated)
        assert (emulated == native).float().mean() > 0.99  # the rest one bf16 step apart: kernels sum in own order
        ulp = native.abs().clamp_min(1e-3) * 2.0**-7
        assert ((emulated - native).abs() <= ulp).all()
        assert not torch.equal(fp32, native)  # the case is sensitive: fp32 differs from bf16


def test_elementwise_ops_stay_fp32_and_nothing_leaks_outside():
    x = torch.randn(100) * 1.001
    with BF16Rounding():
        y = torch.exp(x) + x
    assert torch.equal(y, torch.exp(x) + x) and not _bf16_exact(y)


def test_policy_values_come_out_bf16_rounded_and_actions_move():
    torch.manual_seed(0)
    policy = GCVRLTDMPCPolicy(tiny_config()).eval()
    obs = {IMAGE_KEY: torch.rand(2, 3, IMG, IMG), GOAL_KEY: torch.rand(2, 3, IMG, IMG),
           "observation.state": torch.randn(2, STATE_DIM)}
    model = policy.model
    model.fp32_value_out = False  # bf16 autocast as the Fig. 3 cells ran it: Q's last layer in bf16 too
    with torch.no_grad():
        for w in model.q.parameters():  # TD-MPC zero-inits the last layers: give Q something to round
            w.normal_(0, 0.3)
        z = torch.randn(4, policy.config.latent_dim)
        a = torch.rand(4, policy.config.output_features["action"].shape[0]) * 2 - 1
        q_fp32 = model.Q(z, a)
        with BF16Rounding():
            q_bf16 = model.Q(z, a)
    q_fp32, q_bf16 = torch.stack(list(q_fp32)), torch.stack(list(q_bf16))
    assert _bf16_exact(q_bf16) and not torch.equal(q_fp32, q_bf16)
    actions = []
    for ctx in (torch.autocast("cpu", enabled=False), BF16Rounding()):
        policy.reset()
        torch.manual_seed(1)
        with torch.no_grad(), ctx:
            actions.append(policy.select_action(obs))
    assert actions[0].dtype == actions[1].dtype == torch.float32
    assert 0 < (actions[0] - actions[1]).abs().max() < 0.5  # the same plan, bf16-rounded


def test_fp32_modules_stay_fp32_and_the_rest_is_rounded():
    torch.manual_seed(0)
    head, body = torch.nn.Linear(32, 8), torch.nn.Linear(16, 32)
    x = torch.randn(5, 16)
    with BF16Rounding(fp32_modules=[head]):
        h = body(x)
        y = head(h)
        y_again = head(h)
    assert _bf16_exact(h) and torch.equal(y, head(h)) and torch.equal(y, y_again) and not _bf16_exact(y)
    assert not head._forward_pre_hooks and not head._forward_hooks  # removed on exit
    with BF16Rounding():
        assert _bf16_exact(head(h))


def _policy_with_values():
    torch.manual_seed(0)
    policy = GCVRLTDMPCPolicy(tiny_config()).eval()
    with torch.no_grad():
        for w in [*policy.model.q.parameters(), *policy.model.reward.parameters()]:  # zero-init last layers
            w.normal_(0, 0.3)
    z = torch.randn(6, policy.config.latent_dim)
    a = torch.rand(6, policy.config.output_features["action"].shape[0]) * 2 - 1
    return policy, z, a


def test_fp32_value_out_is_the_default_and_keeps_q_and_reward_out_of_bf16():
    policy, z, a = _policy_with_values()
    model = policy.model
    assert policy.config.fp32_value_out and model.fp32_value_out
    with torch.no_grad():
        fp32 = [model.Q(z, a), model.next(z, a)[1]]
        for ctx in (BF16Rounding, lambda: torch.autocast("cpu", dtype=torch.bfloat16)):
            with ctx():
                out = [model.Q(z, a), model.next(z, a)[1]]
            for got, ref in zip(out, fp32):
                assert got.dtype == torch.float32 and not _bf16_exact(got)  # the output itself is not rounded
                assert not torch.equal(got, ref) and torch.allclose(got, ref, rtol=0.05, atol=0.05)  # inputs were
        model.fp32_value_out = False
        with BF16Rounding():
            assert _bf16_exact(model.Q(z, a)) and _bf16_exact(model.next(z, a)[1])


def test_the_planner_view_follows_fp32_value_out():
    from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import planner_view

    policy, z, a = _policy_with_values()
    model = policy.model
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        for flag in (True, False):
            model.fp32_value_out = flag
            view = planner_view(model)
            q, r = view.Q(z.bfloat16(), a.bfloat16()), view.next(z.bfloat16(), a.bfloat16())[1]
            assert (q.dtype, r.dtype) == ((torch.float32,) * 2 if flag else (torch.bfloat16,) * 2)
            assert torch.equal(q.float(), model.Q(z.bfloat16(), a.bfloat16()).float())

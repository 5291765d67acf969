"""Shapes, the batch contract, loss terms (finite, falling), gradient isolation, EMA and BC."""

from __future__ import annotations

import pytest
import torch
from tests.policies.conftest import ACTION_DIM, GOAL_KEY, IMAGE_KEY, IMG, STATE_DIM, fixed_batches, tiny_config

from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy
from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import bf16_runs_natively
from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import conv_layout


def _obs(b=1):
    return {
        IMAGE_KEY: torch.rand(b, 3, IMG, IMG),
        GOAL_KEY: torch.rand(b, 3, IMG, IMG),
        "observation.state": torch.randn(b, STATE_DIM),
    }


def test_delta_indices_and_defaults():
    cfg = tiny_config(horizon=5)
    assert cfg.observation_delta_indices == [-1, 0, 1, 2, 3, 4, 5]
    assert cfg.action_delta_indices == [0, 1, 2, 3, 4]
    assert cfg.reward_delta_indices == [0, 1, 2, 3, 4]
    d = type(cfg)(device="cpu")  # MoDem's Adroit defaults
    assert (d.iterations, d.num_samples, d.num_elites, d.num_pi_trajs) == (8, 512, 64, 25)
    assert (d.latent_dim, d.mlp_dim, d.tau, d.update_freq, d.discount) == (50, 512, 0.01, 2, 0.99)
    assert conv_layout(84) == [(7, 2), (5, 2), (3, 2), (3, 2)]  # TD-MPC's 84 px encoder
    assert conv_layout(224) == [(7, 2), (5, 2)] + [(3, 2)] * 4  # MoDem's 224 px encoder


def test_forward_shapes_and_terms(tiny_dataset_root):
    cfg = tiny_config()
    (batch,) = fixed_batches(tiny_dataset_root, cfg, n_batches=1)
    assert batch[IMAGE_KEY].shape == (8, cfg.horizon + 2, 3, IMG, IMG)
    assert batch["action"].shape == (8, cfg.horizon, ACTION_DIM)
    assert batch["next.reward"].shape == (8, cfg.horizon)
    policy = GCVRLTDMPCPolicy(cfg)
    loss, info = policy.forward(batch)
    assert loss.ndim == 0 and torch.isfinite(loss)
    for key in ("consistency", "reward", "value", "pi", "total"):
        assert isinstance(info[key], float) and info[key] == info[key]
    policy.set_phase("bc")
    loss, info = policy.forward(batch)
    assert set(info) == {"bc", "total"}


def test_goal_image_is_ignored_unless_enabled():
    torch.manual_seed(0)
    policy = GCVRLTDMPCPolicy(tiny_config()).eval()
    obs = _obs()
    z1 = policy._encode_single(obs)
    policy.reset()
    z2 = policy._encode_single({**obs, GOAL_KEY: torch.rand(1, 3, IMG, IMG)})
    assert torch.equal(z1, z2)
    assert policy.model.encoder.convs[0].in_channels == 6  # 2 stacked frames of the camera only
    goal_policy = GCVRLTDMPCPolicy(tiny_config(use_goal_image=True)).eval()
    assert goal_policy.model.encoder.convs[0].in_channels == 9
    z3 = goal_policy._encode_single(obs)
    goal_policy.reset()
    z4 = goal_policy._encode_single({**obs, GOAL_KEY: torch.rand(1, 3, IMG, IMG)})
    assert not torch.equal(z3, z4)


def test_other_camera_names():
    from lerobot.configs import FeatureType, PolicyFeature

    cfg = tiny_config(
        input_features={
            "observation.images.left": PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
            "observation.images.right": PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
            "observation.state": PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
        }
    )
    policy = GCVRLTDMPCPolicy(cfg)
    assert policy.model.encoder.convs[0].in_channels == 12
    obs = {k: torch.rand(2, 3, IMG, IMG) for k in cfg.camera_keys} | {"observation.state": torch.randn(2, STATE_DIM)}
    assert policy.select_action(obs).shape == (2, ACTION_DIM)


def test_select_action_modes_and_reset():
    torch.manual_seed(0)
    policy = GCVRLTDMPCPolicy(tiny_config())
    obs = _obs(3)
    a = policy.select_action(obs)  # train mode: exploring MPPI
    assert a.shape == (3, ACTION_DIM) and a.abs().max() <= 1.0
    assert policy._prev_mean.shape == (3, policy.plan_horizon, ACTION_DIM)
    assert len(policy._frames) == 2
    policy.reset()
    assert policy._prev_mean is None and len(policy._frames) == 0
    prior = policy.select_action(obs, use_prior=True)  # seeding: pi(z) + clipped N(0, prior_std)
    policy.eval()
    policy.reset()
    mean = policy.select_action(obs, use_prior=True)
    assert (prior - mean).abs().max() <= policy.config.prior_noise_clip + 1e-6
    policy.reset()
    noisy = policy.select_action(obs, use_prior=True, std=0.5)
    assert noisy.abs().max() <= 1.0 and not torch.equal(noisy, mean)
    assert policy.predict_action_chunk(obs).shape == (3, 1, ACTION_DIM)


def _prior_action(policy, obs, seed, **kwargs):
    policy.reset()
    torch.manual_seed(seed)
    return policy.select_action(obs, use_prior=True, **kwargs)


def test_prior_noise_is_min_std_unless_overridden():
    """One noise setting: the train-mode prior (seeding) uses min_std unless prior_std overrides it; eval: none."""
    torch.manual_seed(0)
    obs = _obs(3)
    policy = GCVRLTDMPCPolicy(tiny_config(min_std=0.2)).train()
    assert policy.config.prior_std is None
    default = _prior_action(policy, obs, 5)
    assert torch.equal(default, _prior_action(policy, obs, 5, std=0.2))
    assert not torch.equal(default, _prior_action(policy, obs, 5, std=0.05))
    policy.config.prior_std = 0.05
    assert torch.equal(_prior_action(policy, obs, 5), _prior_action(policy, obs, 5, std=0.05))
    policy.eval()
    assert torch.equal(_prior_action(policy, obs, 5), _prior_action(policy, obs, 6, std=0.0))


def test_schedules():
    policy = GCVRLTDMPCPolicy(tiny_config(horizon=5))
    assert policy.plan_horizon == 1 and policy.plan_std_floor == pytest.approx(0.1)
    policy.set_training_step(12500)
    assert policy.plan_horizon == 3 and policy.plan_std_floor == pytest.approx(0.05)
    policy.set_training_step(10**6)
    assert policy.plan_horizon == 5


def test_padded_steps_are_masked(tiny_dataset_root):
    cfg = tiny_config()
    (batch,) = fixed_batches(tiny_dataset_root, cfg, n_batches=1)
    policy = GCVRLTDMPCPolicy(cfg)
    batch = dict(batch)
    batch["action_is_pad"] = torch.zeros_like(batch["action_is_pad"])
    batch["action_is_pad"][:, 1:] = True
    torch.manual_seed(1)
    _, info1 = policy.forward(batch)
    batch["next.reward"] = batch["next.reward"].clone()
    batch["next.reward"][:, 1:] = 1e3  # garbage in padded steps must not matter
    torch.manual_seed(1)
    _, info2 = policy.forward(batch)
    assert info1["reward"] == pytest.approx(info2["reward"])


def _train(policy, batches, steps, lr=1e-3):
    opt = torch.optim.Adam(policy.get_optim_params(), lr=lr)
    history = []
    for i in range(steps):
        loss, info = policy.forward(batches[i % len(batches)])
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.model.parameters(), 10.0)
        opt.step()
        policy.update()
        history.append(info)
    return history


def test_loss_terms_finite_and_falling(tiny_dataset_root):
    torch.manual_seed(0)
    cfg = tiny_config(discount=0.5, tau=0.1, bc_coef=1.0)
    batches = fixed_batches(tiny_dataset_root, cfg, n_batches=2)
    policy = GCVRLTDMPCPolicy(cfg).train()
    hist = _train(policy, batches, 60)
    for key in ("consistency", "reward", "value", "bc"):
        values = [h[key] for h in hist]
        assert all(v == v and abs(v) < 1e6 for v in values), key
        first, last = sum(values[:6]) / 6, sum(values[-6:]) / 6
        assert last < 0.7 * first, (key, first, last)
    assert all(h["pi"] == h["pi"] for h in hist)


def test_policy_loss_moves_only_pi_and_falls_with_q_fixed(tiny_dataset_root):
    torch.manual_seed(0)
    cfg = tiny_config(consistency_coef=0.0, reward_coef=0.0, value_coef=0.0)
    batches = fixed_batches(tiny_dataset_root, cfg, n_batches=1)
    policy = GCVRLTDMPCPolicy(cfg).train()
    with torch.no_grad():  # a non-trivial, fixed Q
        policy.model.q.w3.normal_(0, 0.1)
    loss, _ = policy.forward(batches[0])
    loss.backward()
    for name, p in policy.model.named_parameters():
        has_grad = p.grad is not None and p.grad.abs().sum() > 0
        assert has_grad == name.startswith("pi_net"), name
    before = {n: p.detach().clone() for n, p in policy.model.named_parameters() if not n.startswith("pi_net")}
    hist = _train(policy, batches, 30, lr=3e-3)
    assert hist[-1]["pi"] < hist[0]["pi"]
    for n, p in policy.model.named_parameters():
        if n in before:
            assert torch.equal(p, before[n]), n


def test_ema_moves_target_toward_online():
    torch.manual_seed(0)
    policy = GCVRLTDMPCPolicy(tiny_config(tau=0.01, update_freq=2))
    with torch.no_grad():
        for p in policy.model.parameters():
            p.add_(torch.randn_like(p))
    online = torch.cat([p.flatten() for p in [*policy.model.encoder.parameters(), *policy.model.q.parameters()]])

    def target():
        return torch.cat([p.flatten() for p in policy.model_target.parameters()])

    t0 = target().clone()
    policy.update()  # odd call: no EMA
    assert torch.equal(target(), t0)
    policy.update()
    t1 = target()
    torch.testing.assert_close(t1, t0 + 0.01 * (online - t0))
    assert (t1 - online).norm() < (t0 - online).norm()


def test_bc_cuts_action_mse(tiny_dataset_root):
    torch.manual_seed(0)
    cfg = tiny_config(phase="bc")
    batches = fixed_batches(tiny_dataset_root, cfg, n_batches=3)
    policy = GCVRLTDMPCPolicy(cfg)

    def action_mse():
        policy.eval()
        errs = []
        with torch.no_grad():
            for b in batches:
                obs, state = policy._stack_window(b)  # pad 0: no augmentation
                a0 = b["action"] if b["action"].ndim == 2 else b["action"][:, 0]  # bc windows: (B, A)
                errs.append(((policy.model.pi(policy.model.encode(obs[:, 0], state[:, 0])) - a0) ** 2).mean())
        policy.train()
        return float(torch.stack(errs).mean())

    before = action_mse()
    _train(policy, batches, 80, lr=3e-3)
    after = action_mse()
    assert after < 0.5 * before, (before, after)


def test_shifted_stacks_match_pad_and_crop():
    """The gather-based shift equals DrQ's replicate-pad + crop, and stacks are oldest frame first."""
    import torch.nn.functional as F  # noqa: N812

    from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import shifted_stacks

    frames = torch.rand(2, 4, 3, 8, 8)
    plain = shifted_stacks(frames, 2, 0)
    assert plain.shape == (2, 3, 6, 8, 8)
    assert torch.equal(plain[:, 1, :3], frames[:, 1]) and torch.equal(plain[:, 1, 3:], frames[:, 2])
    torch.manual_seed(3)
    shifted = shifted_stacks(frames, 2, 2)
    padded = F.pad(plain.flatten(0, 1), (2, 2, 2, 2), mode="replicate")
    crops = {tuple(padded[i, :, y : y + 8, x : x + 8].flatten().tolist()) for i in range(6) for y in range(5) for x in range(5)}
    for i, img in enumerate(shifted.flatten(0, 1)):
        assert tuple(img.flatten().tolist()) in crops


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_shifted_stacks_layouts_agree(dtype):
    """channels_last / bf16 stacks hold the same values (same shifts) as the NCHW fp32 ones, with and without a goal."""
    from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import shifted_stacks

    frames, goal = torch.rand(3, 5, 3, 10, 10), torch.rand(3, 5, 3, 10, 10)
    for g in (None, goal):
        torch.manual_seed(0)
        ref = shifted_stacks(frames, 2, 2, goal=g)
        torch.manual_seed(0)
        out = shifted_stacks(frames, 2, 2, goal=g, dtype=dtype, channels_last=True)
        assert out.shape == ref.shape and out.dtype == dtype
        assert out[:, 1:].transpose(0, 1).flatten(0, 1).is_contiguous(memory_format=torch.channels_last)
        torch.testing.assert_close(out.float(), ref.to(dtype).float(), rtol=0, atol=0)


@pytest.mark.parametrize("bf16", [False, pytest.param(True, marks=pytest.mark.skipif(
    not bf16_runs_natively("cpu"), reason="this CPU has no native bf16: the policy runs fp32 (precision.py)"))])
def test_uint8_windows_with_one_goal_give_the_float_batch_numbers(bf16):
    """The replay buffer's batches (uint8 frames, one uint8 goal per sample) and LeRobot's (float32 in [0, 1], the goal
    repeated over the window) are the same data: same loss and terms bit for bit, in fp32 and under bf16 autocast."""
    from tests.policies.reference_losses import CPU_CONFIG, FS, H, IMG, make_policy

    gen = torch.Generator().manual_seed(0)
    b, t = 4, FS + H
    frames = torch.randint(0, 256, (b, t, 3, IMG, IMG), generator=gen, dtype=torch.uint8)
    goal = torch.randint(0, 256, (b, 3, IMG, IMG), generator=gen, dtype=torch.uint8)
    rest = {"observation.state": torch.randn(b, t, 30, generator=gen),
            "action": torch.rand(b, H, 28, generator=gen) * 2 - 1, "next.reward": -torch.rand(b, H, generator=gen)}
    as_uint8 = {"observation.images.image": frames, "observation.images.goal": goal, **rest}
    as_float = {"observation.images.image": frames.float() / 255,
                "observation.images.goal": (goal.float() / 255)[:, None].expand(-1, t, -1, -1, -1), **rest}
    results = []
    for batch in (as_uint8, as_float):
        torch.manual_seed(1)
        policy = make_policy()
        policy.config.bf16_autocast = bf16
        torch.manual_seed(2)  # same DrQ shifts and prior noise for both
        loss, info = policy.forward(dict(batch))
        results.append((loss.item(), info))
    assert results[0] == results[1]
    assert CPU_CONFIG["bf16_autocast"]  # the CPU config the loop runs is the bf16 case


def test_prioritized_replay_weights_the_model_loss_and_reports_td_priorities(tiny_dataset_root):
    """TD-MPC's PER: unit weights change nothing; a window's weight scales its model loss; the new priority of each
    window is its discounted L1 TD error, sum_t rho^t mask_t sum_i |Q_i - y_t|, and one zero weight removes it."""
    from lerobot_gcvrl.features import PER_WEIGHT_KEY

    cfg = tiny_config()
    (batch,) = fixed_batches(tiny_dataset_root, cfg, n_batches=1)
    policy = GCVRLTDMPCPolicy(cfg)
    torch.manual_seed(3)
    loss_plain, info_plain = policy.forward(batch)
    prio_plain = policy.td_priority
    torch.manual_seed(3)
    loss_ones, _ = policy.forward({**batch, PER_WEIGHT_KEY: torch.ones(8)})
    assert loss_ones.item() == pytest.approx(loss_plain.item(), rel=1e-6)
    assert prio_plain.shape == (8,) and (prio_plain >= 0).all() and not prio_plain.requires_grad
    # Priority by hand from the same forward: the Q(z_t, a_t) of the latent rollout and the TD targets y_t.
    q_pred, q_next = [], []
    orig_q, orig_tq = policy.model.Q, policy.model_target.Q

    def spy_q(z, a, **kw):
        out = orig_q(z, a, **kw)
        if not kw.get("detach_params"):  # the pi loss calls Q with detached parameters
            q_pred.append(out.detach().float())
        return out

    def spy_tq(z, a):
        out = orig_tq(z, a)
        q_next.append(out.float())
        return out

    policy.model.Q, policy.model_target.Q = spy_q, spy_tq
    torch.manual_seed(3)
    policy.forward(batch)
    policy.model.Q, policy.model_target.Q = orig_q, orig_tq
    h = cfg.horizon
    assert len(q_pred) == h and len(q_next) == 1
    y = batch["next.reward"][:, :h].float() + cfg.discount * q_next[0].min(dim=0).values  # (B, H)
    err = (torch.stack(q_pred, dim=-1) - y[None]).abs().sum(dim=0)  # (B, H)
    w_t = cfg.rho ** torch.arange(h, dtype=torch.float32) * policy._valid_mask(batch, h).float()
    assert policy.td_priority == pytest.approx((w_t * err).sum(dim=1), rel=1e-4, abs=1e-5)
    assert torch.equal(policy.td_priority, prio_plain)  # same seed, same numbers
    # A zero weight on every window but one leaves 1/8 of that window's model loss.
    w = torch.zeros(8)
    w[2] = 1.0
    torch.manual_seed(3)
    loss_one, _ = policy.forward({**batch, PER_WEIGHT_KEY: w})
    assert loss_one.item() != pytest.approx(loss_plain.item())
    policy.set_phase("bc")
    policy.forward(batch)
    assert policy.td_priority is None  # phase 1 never updates priorities


def test_bf16_config_runs_fp32_where_the_cpu_has_no_native_bf16(monkeypatch, caplog):
    """A bf16 config (the CPU configs) must act and train on any CPU: fp32 where oneDNN has no bf16 convs (they fail
    there, and emulated bf16 matmuls ran BC ~8x slower), with one warning."""
    from lerobot_gcvrl.policies.gcvrl_tdmpc import precision

    policy = GCVRLTDMPCPolicy(tiny_config(bf16_autocast=True)).eval()
    assert policy.use_bf16 == precision.bf16_runs_natively("cpu")
    policy.reset()
    assert policy.select_action(_obs(2)).shape == (2, ACTION_DIM)  # raised on an AVX2-only CPU before the fallback
    monkeypatch.setattr(precision, "bf16_runs_natively", lambda device_type: False)
    precision._warn_once.cache_clear()
    caplog.clear()
    with caplog.at_level("WARNING"):
        assert precision.resolve_bf16(True, "cpu") is False and precision.resolve_bf16(True, "cpu") is False
    assert sum("no native bf16" in r.message for r in caplog.records) == 1
    assert precision.resolve_bf16(False, "cpu") is False

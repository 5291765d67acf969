"""MPPI on a fixed synthetic latent model, and the save/load round trip (weights, config, processors)."""

from __future__ import annotations

import torch
from tests.policies.conftest import ACTION_DIM, GOAL_KEY, IMAGE_KEY, IMG, STATE_DIM, tiny_config

from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy
from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig
from lerobot_gcvrl.policies.gcvrl_tdmpc.planner import estimate_value, plan


class QuadraticModel:
    """z' = z + 0.2 a, r = -||z' - g||^2 (g in the reachable box), pi = 0, Q = 0. Deterministic and known."""

    action_dim = 6

    def __init__(self):
        self.goal = torch.tensor([0.5, -0.4, 0.3, 0.0, -0.6, 0.2])

    def next(self, z, a):
        z = z + 0.2 * a
        return z, -((z - self.goal) ** 2).sum(-1)

    def pi(self, z, std=0.0, clip=0.3):
        return torch.zeros(*z.shape[:-1], self.action_dim)

    def Q(self, z, a):  # noqa: N802
        return torch.zeros(2, *z.shape[:-1])


def test_mppi_beats_random_sampling_at_equal_budget():
    torch.manual_seed(0)
    model = QuadraticModel()
    cfg = GCVRLTDMPCConfig(iterations=6, num_samples=128, num_elites=16, num_pi_trajs=4)
    z = torch.zeros(4, 6)
    action, mean = plan(model, z, cfg, horizon=5, std_floor=0.05, explore=False)
    assert action.shape == (4, 6) and mean.shape == (4, 5, 6)
    assert action.abs().max() <= 1.0 and mean.abs().max() <= 1.0
    mppi_value = estimate_value(model, z, mean, cfg)  # (4,)
    budget = cfg.iterations * (cfg.num_samples + cfg.num_pi_trajs)
    rand = torch.rand(4, budget, 5, 6) * 2 - 1
    rand_value = estimate_value(model, z[:, None].expand(4, budget, 6).reshape(-1, 6), rand.view(-1, 5, 6), cfg)
    best_random = rand_value.view(4, budget).max(dim=1).values
    assert (mppi_value > best_random).all(), (mppi_value, best_random)
    explore, _ = plan(model, z, cfg, horizon=5, std_floor=0.05, prev_mean=mean, explore=True)
    assert explore.abs().max() <= 1.0


def test_mppi_on_policy_world_model_samples_in_bounds_and_plans():
    """The final clamp of plan() and select_action() would hide out-of-range samples, so look at the planner's own
    mean (a weighted average of its samples, never clamped): in [-1, 1] only if every sample was. And the plan must
    be a plan: eval acts on the mean's first action, whose sequence beats doing nothing and the policy prior."""
    torch.manual_seed(0)
    policy = GCVRLTDMPCPolicy(tiny_config(horizon=5))
    policy.set_training_step(10**6)
    with torch.no_grad():  # large weights push the elites to the bounds: unclamped samples would leave them
        torch.nn.init.normal_(policy.model.reward[-1].weight)  # zero-initialised heads: every plan would score 0
        torch.nn.init.normal_(policy.model.q.w3)
        for p in policy.model.parameters():
            p.mul_(5.0)
    obs = {
        IMAGE_KEY: torch.rand(2, 3, IMG, IMG),
        GOAL_KEY: torch.rand(2, 3, IMG, IMG),
        "observation.state": torch.randn(2, STATE_DIM),
    }
    cfg, h = policy.config, policy.plan_horizon
    with torch.no_grad():
        z = policy.model.encode(torch.cat([obs[IMAGE_KEY]] * cfg.frame_stack, dim=1), obs["observation.state"])
    prev = None
    for _ in range(3):  # warm starts too
        action, mean = plan(policy.model, z, cfg, h, policy.plan_std_floor, prev_mean=prev)
        assert torch.isfinite(mean).all() and mean.abs().max() <= 1.0 + 1e-6
        assert torch.equal(action, mean[:, 0])
        value = estimate_value(policy.model, z, mean, cfg)
        assert (value > estimate_value(policy.model, z, torch.zeros_like(mean), cfg)).all()
        prior = torch.stack([policy.model.pi(z)] * h, dim=1)  # pi(z_0) repeated: the prior's first action plan
        assert (value > estimate_value(policy.model, z, prior, cfg)).all()
        prev = mean
    a = policy.train().select_action(obs)  # exploring: the elite's action + noise, clamped at the end
    assert torch.isfinite(a).all() and a.abs().max() <= 1.0 and not torch.equal(a, mean[:, 0])


def test_save_load_round_trip_identical_actions(tmp_path):
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_gcvrl.policies.gcvrl_tdmpc.processor_gcvrl_tdmpc import make_gcvrl_tdmpc_pre_post_processors

    torch.manual_seed(0)
    cfg = tiny_config(horizon=5)
    policy = GCVRLTDMPCPolicy(cfg)
    policy.set_training_step(20000)
    policy.update()
    pre, post = make_gcvrl_tdmpc_pre_post_processors(cfg, dataset_stats=None)
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    assert (tmp_path / "model.safetensors").exists() and (tmp_path / "config.json").exists()

    loaded = GCVRLTDMPCPolicy.from_pretrained(tmp_path)
    assert int(loaded.training_step) == 20000 and int(loaded.num_updates) == 1
    assert loaded.plan_horizon == policy.plan_horizon
    for (n1, p1), (n2, p2) in zip(policy.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert n1 == n2 and torch.equal(p1, p2), n1
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))

    raw = {
        IMAGE_KEY: torch.rand(3, IMG, IMG),
        GOAL_KEY: torch.rand(3, IMG, IMG),
        "observation.state": torch.randn(STATE_DIM),
    }
    policy.eval()
    for use_prior in (False, True):
        actions = []
        for pol, p_in, p_out in ((policy, pre, post), (loaded, pre2, post2)):
            pol.reset()
            torch.manual_seed(123)
            seq = [p_out(pol.select_action(p_in(dict(raw)), use_prior=use_prior)) for _ in range(2)]
            actions.append(torch.stack(seq))
        assert actions[0].shape == (2, 1, ACTION_DIM)
        assert torch.equal(actions[0], actions[1])
    # train mode (exploration noise) is reproducible too under the same seed
    outs = []
    for pol in (policy, loaded):
        pol.train().reset()
        torch.manual_seed(7)
        outs.append(pol.select_action(pre(dict(raw))))
    assert torch.equal(outs[0], outs[1])

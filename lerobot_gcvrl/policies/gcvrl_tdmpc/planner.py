"""MPPI in latent space (TD-MPC's `plan`), batched over environments: (B, samples, horizon, action_dim) at once.

Value of an action sequence: sum_t gamma^t R(z_t, a_t) + gamma^H min(Q1, Q2)(z_H, pi(z_H)).
Samples: `num_samples` from N(mean, std) clamped to [-1, 1], plus `num_pi_trajs` rollouts of the policy prior (drawn
once per plan and reused across iterations, so their value is computed once). The top `num_elites` are weighted by
exp(temperature (v - max v)); the mean moves with momentum, the std is clamped to [std_floor, max_std].
The settings are the policy config's own fields (no copy of them); horizon and std_floor follow its schedules.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import PlannerView, WorldModel, planner_view

if TYPE_CHECKING:
    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig


def estimate_value(model: WorldModel | PlannerView, z: Tensor, actions: Tensor, cfg: GCVRLTDMPCConfig) -> Tensor:
    """z (M, L), actions (M, T, A) -> (M,) discounted reward + terminal min Q (pi's noise: cfg.min_std)."""
    value = torch.zeros(z.shape[0], device=z.device, dtype=torch.float32)
    discount = 1.0
    for t in range(actions.shape[1]):
        z, r = model.next(z, actions[:, t])
        value = value + discount * r.float()
        discount *= cfg.discount
    q = model.Q(z, model.pi(z, cfg.min_std, cfg.prior_noise_clip)).float()
    return value + discount * q.min(dim=0).values


@torch.no_grad()
def plan(
    model: WorldModel,
    z: Tensor,
    cfg: GCVRLTDMPCConfig,
    horizon: int,
    std_floor: float,
    prev_mean: Tensor | None = None,
    explore: bool = False,
) -> tuple[Tensor, Tensor]:
    """Plan from latents z (B, L). Returns (action (B, A) in [-1, 1], final mean (B, T, A) for warm starts).

    cfg: the policy's GCVRLTDMPCConfig (iterations, num_samples, num_elites, num_pi_trajs, temperature, momentum,
    max_std, discount; pi's noise min_std and prior_noise_clip). horizon and std_floor (the lower clamp of the
    sampling std) are the values of the policy's schedules at this step.
    prev_mean: the previous call's mean; shifted by one step as the initial mean (warm start).
    explore=False (eval): act on the mean's first action. explore=True (train): sample one elite by its score and add
    std * N(0, 1) noise, as TD-MPC.
    """
    if isinstance(model, WorldModel):
        model = planner_view(model)  # under autocast: the weights cast once per weight change, not once per op
    b, latent = z.shape
    a_dim = model.action_dim
    n, p = cfg.num_samples, cfg.num_pi_trajs

    # Policy-prior trajectories (fixed across iterations) and their values (once, or every iteration with
    # cfg.pi_value_every_iteration, as TD-MPC).
    every = cfg.pi_value_every_iteration
    pi_actions = pi_value = None
    if p > 0:
        zp = z[:, None].expand(b, p, latent).reshape(b * p, latent)
        acts = []
        zt = zp
        for _ in range(horizon):
            a = model.pi(zt, cfg.min_std, cfg.prior_noise_clip)
            acts.append(a)
            zt, _ = model.next(zt, a)
        pi_actions = torch.stack(acts, dim=1).float().view(b, p, horizon, a_dim)
        if not every:
            pi_value = estimate_value(model, zp, pi_actions.view(b * p, horizon, a_dim).to(zp.dtype), cfg).view(b, p)

    mean = torch.zeros(b, horizon, a_dim, device=z.device)
    if prev_mean is not None and prev_mean.shape[0] == b:
        keep = min(horizon, prev_mean.shape[1] - 1)
        if keep > 0:
            mean[:, :keep] = prev_mean[:, 1 : keep + 1].to(mean)
    std = torch.full_like(mean, cfg.max_std)
    m = n + p if every and p > 0 else n  # sequences valued per iteration
    zs = z[:, None].expand(b, m, latent).reshape(b * m, latent)

    for _ in range(cfg.iterations):
        noise = torch.randn(b, n, horizon, a_dim, device=z.device)
        actions = (mean[:, None] + std[:, None] * noise).clamp_(-1.0, 1.0)
        if p > 0 and every:
            actions = torch.cat([actions, pi_actions], dim=1)
        value = estimate_value(model, zs, actions.reshape(b * m, horizon, a_dim).to(zs.dtype), cfg).view(b, m)
        if p > 0 and not every:
            actions = torch.cat([actions, pi_actions], dim=1)
            value = torch.cat([value, pi_value], dim=1)
        value = torch.nan_to_num(value, nan=-1e9)
        elite_value, elite_idx = value.topk(cfg.num_elites, dim=1)  # (B, K)
        elite_actions = actions.gather(
            1, elite_idx[:, :, None, None].expand(b, cfg.num_elites, horizon, a_dim)
        )  # (B, K, T, A)
        score = torch.exp(cfg.temperature * (elite_value - elite_value.max(dim=1, keepdim=True).values))
        score = score / score.sum(dim=1, keepdim=True)
        w = score[:, :, None, None]
        elite_mean = (w * elite_actions).sum(dim=1)
        elite_std = ((w * (elite_actions - elite_mean[:, None]) ** 2).sum(dim=1)).sqrt()
        std = elite_std.clamp(std_floor, cfg.max_std)
        mean = cfg.momentum * mean + (1.0 - cfg.momentum) * elite_mean

    return _first_action(mean, std, elite_actions, score, explore, cfg.eval_action).clamp(-1.0, 1.0), mean


def _first_action(mean: Tensor, std: Tensor, elite_actions: Tensor, score: Tensor, explore: bool,
                  eval_action: str) -> Tensor:
    """(B, A): explore (train): one elite drawn by its score + std * N(0, 1), as TD-MPC; eval: the mean's first
    action, or with eval_action="elite" (TD-MPC's / MoDem's eval) an elite drawn by its score, without noise."""
    if not explore and eval_action != "elite":
        return mean[:, 0]
    pick = torch.multinomial(score, 1).squeeze(1)  # (B,)
    action = elite_actions[torch.arange(score.shape[0], device=score.device), pick, 0]
    return action + std[:, 0] * torch.randn_like(action) if explore else action

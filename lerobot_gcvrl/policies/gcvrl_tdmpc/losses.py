"""Losses: Eq. 2 of TD-MPC (consistency, reward, TD value), the policy loss, and MoDem's BC loss.

Inputs (stacked and augmented by the policy glue):
  obs (B, H+1, C, h, w) randomly shifted frame stacks aug(o_0)..aug(o_H), one shift per sample and step, or None
  (state-only); state (B, H+1, S) or None; actions (B, H, A); rewards (B, H);
  mask (B, H) with 1 where step t (a_t, r_t, o_{t+1}) is real data.
Per-sample model loss = sum_t rho^t mask_t (c_coef ||d(z_t,a_t) - h_tgt(aug o_{t+1})||^2_mean
                                            + r_coef (R(z_t,a_t) - r_t)^2 + v_coef sum_i (Q_i(z_t,a_t) - y_t)^2),
  y_t = r_t + gamma min_i Q_tgt_i(z'_{t+1}, pi(z'_{t+1})) with z'_{t+1} = h(aug o_{t+1}) (online encoder, no grad).
BC auxiliary (cfg.bc_coef > 0) = MSE(pi(z_0), a_0).
Policy loss = -sum_t rho^t mask min_i Q_i(sg z_t, pi(sg z_t)) with Q's parameters detached (moves pi only).
Prioritized replay (TD-MPC's PER): the per-sample model loss is weighted by the window's importance weight, and each
window's new priority is sum_t rho^t mask_t sum_i |Q_i(z_t, a_t) - y_t|.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor

from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import TargetModel, WorldModel


def bc_loss(model: WorldModel, obs0: Tensor, state0: Tensor | None, action0: Tensor) -> Tensor:
    """MoDem phase 1: MSE(pi(h(aug(o_0))), a_0) with obs0 already augmented; gradient into encoder and pi."""
    z = model.encode(obs0, state0)
    return F.mse_loss(model.pi(z).float(), action0)


def tdmpc_loss(
    model: WorldModel,
    target: TargetModel,
    obs: Tensor,
    state: Tensor | None,
    actions: Tensor,
    rewards: Tensor,
    mask: Tensor,
    cfg,
    weights: Tensor | None = None,
    include_pi: bool = True,
) -> tuple[Tensor, dict[str, Tensor], Tensor]:
    """Returns (loss to backprop, dict of detached terms, (B,) detached priorities). `weights` (B,): importance
    weights of prioritized replay (None: uniform). include_pi=False: no policy loss; terms["pi_inputs"] then holds
    (zs, z_mask) for `policy_loss` after the model's step (TD-MPC's update order)."""
    b, horizon = actions.shape[:2]
    mask = mask.float()
    rho = cfg.rho ** torch.arange(horizon + 1, device=actions.device, dtype=torch.float32)  # (H+1,)

    z = model.encode(None if obs is None else obs[:, 0], None if state is None else state[:, 0])
    with torch.no_grad():
        # (H*B, C, h, w) step-major: a view (no copy) of the policy's step-major stacks; the same augmented o_{t+1}
        # feed the online and the target encoder. obs None: state-only.
        next_obs = None if obs is None else obs[:, 1:].transpose(0, 1).flatten(0, 1)
        next_state = None if state is None else state[:, 1:].transpose(0, 1).flatten(0, 1)
        z_next_tgt = target.encoder(next_obs, next_state).float().view(horizon, b, -1).transpose(0, 1)
        # (B, H, L) contiguous, so pi's noise is drawn in the same order as before
        z_next = model.encode(next_obs, next_state).view(horizon, b, -1).transpose(0, 1).contiguous()
        a_next = model.pi(z_next, cfg.min_std, cfg.prior_noise_clip)
        q_next = target.Q(z_next, a_next).float().min(dim=0).values  # (B, H)
        td_target = rewards + cfg.discount * q_next

    # Latent rollout with the data actions.
    latents = [z]
    q_preds, r_preds = [], []
    for t in range(horizon):
        q_preds.append(model.Q(z, actions[:, t]))  # (2, B)
        z, r = model.next(z, actions[:, t])
        r_preds.append(r)
        latents.append(z)
    z_pred = torch.stack(latents[1:], dim=1).float()  # (B, H, L)
    q_pred = torch.stack(q_preds, dim=-1).float()  # (2, B, H)
    r_pred = torch.stack(r_preds, dim=-1).float()  # (B, H)

    w_t = rho[None, :horizon] * mask  # (B, H)
    consistency = ((z_pred - z_next_tgt) ** 2).mean(dim=-1)
    reward = (r_pred - rewards) ** 2
    value = ((q_pred - td_target[None]) ** 2).sum(dim=0)
    consistency = (w_t * consistency).sum(dim=1).clamp(max=cfg.loss_clamp)
    reward = (w_t * reward).sum(dim=1).clamp(max=cfg.loss_clamp)
    value = (w_t * value).sum(dim=1).clamp(max=cfg.loss_clamp)
    per_sample = cfg.consistency_coef * consistency + cfg.reward_coef * reward + cfg.value_coef * value
    model_loss = per_sample.mean() if weights is None else (weights.float() * per_sample).mean()
    with torch.no_grad():
        priority = (w_t * (q_pred - td_target[None]).abs().sum(dim=0)).sum(dim=1).clamp(max=1e4)

    # Policy loss on detached latents z_0..z_H (now, against Q before the step, or later with policy_loss).
    zs = torch.stack([lat.detach() for lat in latents], dim=1)  # (B, H+1, L)
    z_mask = torch.cat([torch.ones(b, 1, device=mask.device), mask], dim=1)  # z_{t+1} is real iff step t is
    pi_loss = policy_loss(model, zs, z_mask, cfg) if include_pi else None

    # TD-MPC scales the model gradient by 1/H; the reported terms are unscaled.
    loss = model_loss / horizon + (cfg.pi_coef * pi_loss if include_pi else 0.0)
    bc = None
    if cfg.bc_coef > 0:  # BC auxiliary on z_0 (gradient into encoder and pi)
        bc = F.mse_loss(model.pi(latents[0]).float(), actions[:, 0])
        loss = loss + cfg.bc_coef * bc
    terms = {
        "consistency": consistency.mean().detach(),
        "reward": reward.mean().detach(),
        "value": value.mean().detach(),
        "model": model_loss.detach(),
        **({"pi": pi_loss.detach()} if include_pi else {}),
        "q_mean": q_pred.mean().detach(),
    }
    if not include_pi:
        terms["pi_inputs"] = (zs, z_mask)
    if bc is not None:
        terms["bc"] = bc.detach()
    return loss, terms, priority


def policy_loss(model: WorldModel, zs: Tensor, z_mask: Tensor, cfg) -> Tensor:
    """-sum_t rho^t mask_t min_i Q_i(z_t, pi(z_t)) over detached latents zs (B, H+1, L), mean over the batch; Q's
    parameters detached: only pi gets gradients."""
    rho = cfg.rho ** torch.arange(zs.shape[1], device=zs.device, dtype=torch.float32)
    q_pi = model.Q(zs, model.pi(zs, cfg.min_std, cfg.prior_noise_clip), detach_params=True).float().min(dim=0).values
    return -(rho[None] * z_mask * q_pi).sum(dim=1).mean()

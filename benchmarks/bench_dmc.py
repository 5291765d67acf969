"""Benchmark: one update and one plan of the state-only gcvrl_tdmpc at TD-MPC's DMControl settings, beside a plain
PyTorch TD-MPC-shaped peer (separate nn.Sequential d/R/Q1/Q2/pi, a per-step loop, a second Adam for pi) on the same
shapes: cartpole-swingup (5-d state, 1-d action), batch 512, horizon 5, MLP 512, latent 50; MPPI 512 samples + 25 prior
trajectories, 64 elites, 6 iterations, horizon 5 (and 1, the schedule's start). Each time is also given as a fraction
of its FLOP floor (FLOPs counted by torch.utils.flop_counter over the measured matmul rate at the same threads).

    .venv/bin/python benchmarks/bench_dmc.py --threads 1 --iters 5
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch
from torch import nn
from bench_tdmpc import count_flops as flops  # benchmarks/ is on sys.path when run as a script
from bench_tdmpc import matmul_rate

S, A, B, H, MLP, LAT, ENC = 5, 1, 512, 5, 512, 50, 256


def timed(fn, iters: int) -> float:
    fn()
    times = []
    for _ in range(iters):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


# ------------------------------------------------------------------------------------------------ ours
def ours():
    """(update(), plan(horizon)) of the real policy, algorithm and PER buffer as lerobot-gcvrl-train builds them."""
    from lerobot.policies import make_policy

    import lerobot_gcvrl  # noqa: F401
    from lerobot_gcvrl.envs.configs import DMCEnvConfig
    from lerobot_gcvrl.online.algorithm import TDMPCAlgorithm, TDMPCAlgorithmConfig
    from lerobot_gcvrl.online.buffer import SequenceBuffer
    from lerobot_gcvrl.online.mixer import BalancedMixer, DemoShareSchedule
    from lerobot_gcvrl.online.configuration import OnlineConfig
    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig
    from lerobot_gcvrl.policies.gcvrl_tdmpc.planner import plan

    cfg = GCVRLTDMPCConfig(device="cpu", push_to_hub=False, frame_stack=1, optimizer_lr=1e-3, iterations=6,
                           num_samples=512, num_elites=64, num_pi_trajs=25, drop_n_last_frames=5)
    policy = make_policy(cfg, env_cfg=DMCEnvConfig(task="cartpole-swingup"))
    buf = SequenceBuffer(10_000, [], None, S, A)
    rng = np.random.default_rng(0)
    for _ in range(40):
        buf.add_episode({}, rng.normal(size=(125, S)).astype(np.float32),
                        rng.uniform(-1, 1, (125, A)).astype(np.float32), rng.uniform(0, 8, 125).astype(np.float32))
    mixer = BalancedMixer(buf, None, DemoShareSchedule("none"), policy.config.window, seed=0, drop_n_last_frames=5,
                          prioritized=OnlineConfig(prioritized_replay=True).prioritized())
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())
    algo = TDMPCAlgorithm(policy, optimizer, TDMPCAlgorithmConfig.from_policy_config(cfg))
    algo.priority_sink = mixer.update_priorities
    batches = mixer.get_iterator(B)

    def update():
        algo.update(batches)

    z = torch.randn(1, LAT)

    def planner(horizon):
        return lambda: plan(policy.model, z, policy.config, horizon, 0.5, explore=True)

    return update, planner, lambda: next(batches)


# ------------------------------------------------------------------------------------------------ peer
def mlp(i, o):
    return nn.Sequential(nn.Linear(i, MLP), nn.ELU(), nn.Linear(MLP, MLP), nn.ELU(), nn.Linear(MLP, o))


def q_net():
    return nn.Sequential(nn.Linear(LAT + A, MLP), nn.LayerNorm(MLP), nn.Tanh(), nn.Linear(MLP, MLP), nn.ELU(),
                         nn.Linear(MLP, 1))


class Peer(nn.Module):
    """TD-MPC's shapes in plain modules (not its code): h, d, R, pi, Q1, Q2; target = a deep copy."""

    def __init__(self):
        super().__init__()
        self.h = nn.Sequential(nn.Linear(S, ENC), nn.ELU(), nn.Linear(ENC, LAT))
        self.d, self.r, self.pi = mlp(LAT + A, LAT), mlp(LAT + A, 1), mlp(LAT, A)
        self.q1, self.q2 = q_net(), q_net()

    def policy(self, z, std=0.05):
        mu = torch.tanh(self.pi(z))
        return (mu + (torch.randn_like(mu) * std).clamp(-0.3, 0.3)).clamp(-1, 1)


def peer():
    model = Peer()
    target = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    pi_opt = torch.optim.Adam(model.pi.parameters(), lr=1e-3)
    obs, act, rew = torch.randn(H + 1, B, S), torch.rand(H, B, A) * 2 - 1, torch.rand(H, B)

    def update():
        z = model.h(obs[0])
        zs, loss = [z.detach()], 0
        for t in range(H):
            x = torch.cat([z, act[t]], -1)
            q1, q2 = model.q1(x), model.q2(x)
            z, r = model.d(x), model.r(x)
            with torch.no_grad():
                nz_t = target.h(obs[t + 1])
                nz = model.h(obs[t + 1])
                xn = torch.cat([nz, model.policy(nz)], -1)
                y = rew[t, :, None] + 0.99 * torch.min(target.q1(xn), target.q2(xn))
            zs.append(z.detach())
            loss = loss + 0.5**t * (2 * ((z - nz_t) ** 2).mean(-1, keepdim=True) + 0.5 * (r - rew[t, :, None]) ** 2
                                    + 0.1 * ((q1 - y) ** 2 + (q2 - y) ** 2))
        opt.zero_grad(set_to_none=True)
        (loss.mean() / H).backward()
        nn.utils.clip_grad_norm_(model.parameters(), 10)
        opt.step()
        pi_opt.zero_grad(set_to_none=True)
        pi_loss = 0
        for t, zt in enumerate(zs):
            xa = torch.cat([zt, model.policy(zt)], -1)
            pi_loss = pi_loss - 0.5**t * torch.min(model.q1(xa), model.q2(xa)).mean()
        pi_loss.backward()
        nn.utils.clip_grad_norm_(model.pi.parameters(), 10)
        pi_opt.step()
        model.zero_grad(set_to_none=True)
        with torch.no_grad():
            for p, pt in zip(model.parameters(), target.parameters()):
                pt.lerp_(p, 0.01)

    @torch.no_grad()
    def planner(horizon):
        def run():
            z = model.h(torch.randn(1, S)).repeat(537, 1)
            mean, std = torch.zeros(horizon, A), torch.full((horizon, A), 2.0)
            pi_a = []
            zp = z[:25]
            for _ in range(horizon):
                pi_a.append(model.policy(zp))
                zp = model.d(torch.cat([zp, pi_a[-1]], -1))
            pi_a = torch.stack(pi_a)
            for _ in range(6):
                a = torch.cat([(mean[:, None] + std[:, None] * torch.randn(horizon, 512, A)).clamp(-1, 1), pi_a], 1)
                zt, g = z, 0
                for t in range(horizon):
                    x = torch.cat([zt, a[t]], -1)
                    zt, g = model.d(x), g + 0.99**t * model.r(x)
                x = torch.cat([zt, model.policy(zt)], -1)
                g = g + 0.99**horizon * torch.min(model.q1(x), model.q2(x))
                v, idx = g.squeeze(1).topk(64)
                w = torch.softmax(0.5 * v, 0)
                elite = a[:, idx]
                m = (w[None, :, None] * elite).sum(1)
                std = ((w[None, :, None] * (elite - m[:, None]) ** 2).sum(1)).sqrt().clamp(0.5, 2)
                mean = 0.1 * mean + 0.9 * m
        return run

    return update, planner


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--iters", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    rate = matmul_rate(torch.float32)
    our_update, our_plan, our_sample = ours()
    peer_update, peer_plan = peer()
    rows = [("update (B=512, H=5)", our_update, peer_update)]
    for h in (5, 1):
        rows.append((f"plan (512+25 x 6 it, H={h})", our_plan(h), peer_plan(h)))
    print(f"threads {args.threads}, fp32 matmul {rate / 1e9:.0f} GFLOP/s; median of {args.iters}")
    print("| what | ours (s) | peer (s) | ours / FLOP floor | peer / FLOP floor |")
    print("|---|---|---|---|---|")
    for name, mine, theirs in rows:
        t_ours, t_peer = timed(mine, args.iters), timed(theirs, args.iters)
        f_ours, f_peer = flops(mine), flops(theirs)
        print(f"| {name} | {t_ours:.3f} | {t_peer:.3f} | {t_ours / (f_ours / rate):.2f}x | "
              f"{t_peer / (f_peer / rate):.2f}x |")
    print(f"| of which: draw a PER batch of 512 windows | {timed(our_sample, args.iters):.3f} | | | |")


if __name__ == "__main__":
    main()

"""Experiment: how the held-out value-order rho of in-domain VIP moves during training, for the live weights and
for Polyak averages of them (the figure behind `--ema-decay` and `--demo-share`; results/vip/README.md).

Trains the v2 recipe (door demos 0-2 + 16 state-interpolated door episodes, 5 goal frames appended) and every 25
steps scores rho on held-out demos 3-4 (never trained on, and not used to pick anything inside a run).

    python results/vip/rho_during_training.py --seed 0 --steps 400 --demo-share 0.5 --out results/vip/rho_s0_share0.5.json
    python results/vip/rho_during_training.py --plot results/vip/rho_*.json --png results/vip/rho_during_training_ema.png
"""

import argparse
import json
from pathlib import Path

import numpy as np

DECAYS = (0.9, 0.95, 0.98, 0.99)


def run(seed: int, steps: int, demo_share: float | None, out: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_gcvrl.reward_eval.eval_episodes import dataset_episodes
    from lerobot_gcvrl.reward_eval.reward_quality import value_order_rho
    from lerobot_gcvrl.reward_eval.videos import collect_videos, video_weights
    from lerobot_gcvrl.rewards.vip_reward import VIPReward
    from lerobot_gcvrl.rewards.vip_training import VIPTrainingConfig, WeightAverage, train_vip

    # lerobot-gcvrl-train-vip --dataset datasets/gcvrl_adroit_door --train-episodes 0 1 2 --synthetic-door 16
    # --append-goal 5's videos
    videos, _, n_dataset = collect_videos(["datasets/gcvrl_adroit_door"], train_episodes=[0, 1, 2], synthetic_door=16,
                                          append_goal=5)
    held = dataset_episodes(LeRobotDataset("local/door", root="datasets/gcvrl_adroit_door"), [3, 4])
    averages, rows, calls = {}, [], {"n": 0}

    def rho(enc) -> float:
        was = enc.training
        r = float(np.mean([value_order_rho(VIPReward(enc).values(ep.frames, ep.goal)) for ep in held]))
        enc.train(was)
        return r

    def eval_fn(enc):  # called before training and after every step (eval_every=1) with the live weights
        if not averages:
            averages.update({d: WeightAverage(enc, d) for d in DECAYS})
            return {}
        for avg in averages.values():
            avg.update(enc)
        calls["n"] += 1
        if calls["n"] % 25 == 0:
            row = {"step": calls["n"], "live": rho(enc), **{f"ema{d}": rho(a.module) for d, a in averages.items()}}
            print(json.dumps(row), flush=True)
            rows.append(row)
        return {}

    config = VIPTrainingConfig(steps=steps, seed=seed, num_threads=1, ema_decay=None, eval_every=1)
    train_vip(videos, config, eval_fn=eval_fn, progress=False,
              video_weights=video_weights(len(videos), n_dataset, demo_share))
    out.write_text(json.dumps({"seed": seed, "demo_share": demo_share, "rows": rows}, indent=1))


def plot(files: list[Path], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [json.loads(f.read_text()) for f in files]
    fig, axes = plt.subplots(1, len(runs), figsize=(4 * len(runs), 3.2), dpi=90, sharey=True, squeeze=False)
    for ax, r in zip(axes[0], runs):
        steps = [row["step"] for row in r["rows"]]
        for key in ["live", *(f"ema{d}" for d in DECAYS)]:
            ax.plot(steps, [row[key] for row in r["rows"]], label=key, lw=2 if key in ("live", "ema0.99") else 1)
        ax.axhline(0.8, color="k", ls=":", lw=1)
        share = "uniform" if r["demo_share"] is None else f"demo share {r['demo_share']}"
        ax.set_title(f"seed {r['seed']}, {share}", fontsize=9)
        ax.set_xlabel("VIP training step")
    axes[0][0].set_ylabel("rho on held-out demos 3-4")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png)
    print(f"wrote {png}")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--demo-share", type=float, default=None)
    p.add_argument("--out", type=Path)
    p.add_argument("--plot", type=Path, nargs="*")
    p.add_argument("--png", type=Path, default=Path("results/vip/rho_during_training_ema.png"))
    a = p.parse_args()
    if a.plot:
        plot(a.plot, a.png)
    else:
        run(a.seed, a.steps, a.demo_share, a.out)

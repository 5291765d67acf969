"""lerobot-gcvrl-eval-vip-reward: how good is a VIP reward? rho of V(s_t; g) vs t and the success/random gap.

Examples
    # held-out door demos + random-policy episodes, three reward models:
    lerobot-gcvrl-eval-vip-reward --dataset datasets/gcvrl_adroit_door --eval-episodes 3 4 --random-episodes 4 \
        --model "random-init ResNet-50=random50" --model "in-domain VIP=outputs/vip_door" \
        --model "official VIP=~/.vip/resnet50/model.pt" --output-dir results/vip --tag door
    # no demos: held-out state-interpolated door episodes (seeds from 1000, never used by train_vip)
    lerobot-gcvrl-eval-vip-reward --synthetic-door 6 --random-episodes 4 --model "in-domain VIP=outputs/vip_door_synth"
Writes reward_quality_<tag>.md / .json and value_curves_<tag>.png under --output-dir.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.reward_eval.eval_episodes import dataset_episodes, interpolated_door_episode, random_policy_episode
from lerobot_gcvrl.reward_eval.reward_quality import evaluate_reward_quality, format_table, plot_value_curves
from lerobot_gcvrl.rewards.vip_model import load_vip_encoder
from lerobot_gcvrl.rewards.vip_reward import VIPReward

HELD_OUT_SEED0 = 1000  # env seeds of evaluation episodes; train_vip's env-made episodes use seeds 0..999


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", action="append", default=[], help="NAME=SOURCE (load_vip_encoder source); repeatable")
    p.add_argument("--dataset", "--dataset.root", dest="dataset", default=None,
                   help="LeRobotDataset root with successful episodes")
    p.add_argument("--repo-id", default=None)
    p.add_argument("--eval-episodes", type=int, nargs="*", default=None, help="held-out dataset episodes")
    p.add_argument("--synthetic-door", type=int, default=0, help="held-out state-interpolated door episodes")
    p.add_argument("--random-episodes", type=int, default=4, help="random-policy episodes of --task")
    p.add_argument("--task", default="door")
    p.add_argument("--env-image-size", type=int, default=84)
    p.add_argument("--episode-length", type=int, default=None, help="env-made episodes' length (default: task's)")
    p.add_argument("--goal", choices=("env", "last_frame"), default="env",
                   help="env: the episode's goal image (what the method uses); last_frame: its final frame")
    p.add_argument("--batch-size", type=int, default=50)
    p.add_argument("--seed", type=int, default=0, help="torch seed for random-init models")
    p.add_argument("--device", default="cpu")
    p.add_argument("--output-dir", type=Path, default=Path("results/vip"))
    p.add_argument("--tag", default="door")
    return p


def collect_episodes(args):
    successful, random_policy, sources = [], [], []
    if args.dataset:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lazy: lerobot.datasets takes ~0.7 s to import

        root = Path(args.dataset)
        ds = LeRobotDataset(args.repo_id or f"local/{root.name}", root=root)
        successful += dataset_episodes(ds, args.eval_episodes)
        sources.append(f"{root.name} episodes {args.eval_episodes or 'all'}")
    if args.synthetic_door or args.random_episodes:
        if args.synthetic_door:
            env = GoalImageAdroitEnv(task="door", image_size=args.env_image_size)
            successful += [interpolated_door_episode(env, HELD_OUT_SEED0 + i, args.episode_length) for i in range(args.synthetic_door)]
            env.close()
            sources.append(f"{args.synthetic_door} state-interpolated door episodes (seeds {HELD_OUT_SEED0}+)")
        if args.random_episodes:
            env = GoalImageAdroitEnv(task=args.task, image_size=args.env_image_size)
            random_policy += [random_policy_episode(env, HELD_OUT_SEED0 + i, args.episode_length) for i in range(args.random_episodes)]
            env.close()
            sources.append(f"{args.random_episodes} random-policy {args.task} episodes")
    if not successful:
        raise SystemExit("No successful episodes: pass --dataset and/or --synthetic-door.")
    if args.goal == "last_frame":
        for ep in successful:
            ep.goal = ep.frames[-1].copy()
        for i, ep in enumerate(random_policy):  # random frames are judged against a successful episode's goal
            ep.goal = successful[i % len(successful)].goal
    return successful, random_policy, "; ".join(sources)


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    models = dict(m.split("=", 1) for m in (args.model or ["random-init ResNet-50=random50"]))
    successful, random_policy, source = collect_episodes(args)
    rows, curves = {}, {}
    for name, src in models.items():
        torch.manual_seed(args.seed)
        reward = VIPReward(load_vip_encoder(src, device=args.device), batch_size=args.batch_size)
        quality = evaluate_reward_quality(reward, successful, random_policy)
        rows[name] = quality.row() | {"rho_per_episode": quality.rho_per_episode, "source": src}
        curves[name] = quality.success_curves[0]
        print(f"{name}: rho {quality.rho_mean:.3f} ± {quality.rho_std:.3f}, gap {quality.gap:.4g}, gap_z {quality.gap_z:.2f}")
    args.output_dir.mkdir(parents=True, exist_ok=True)
    table = format_table(rows, args.tag)
    header = f"Data: {source}. Goal: {args.goal}. Success frames: per-frame success of the successful episodes.\n\n"
    (args.output_dir / f"reward_quality_{args.tag}.md").write_text(header + table + "\n")
    (args.output_dir / f"reward_quality_{args.tag}.json").write_text(json.dumps({"data": source, "goal": args.goal, "models": rows}, indent=1))
    plot_value_curves(curves, args.output_dir / f"value_curves_{args.tag}.png", successful[0].success,
                      title=f"V(s_t; g) along {successful[0].source}")
    print(header + table)


if __name__ == "__main__":
    main()

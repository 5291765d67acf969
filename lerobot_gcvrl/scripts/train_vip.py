"""lerobot-gcvrl-train-vip: train an in-domain VIP encoder (Eq. 3) on demo datasets and/or env-made episodes.

Examples
    # on the door demos (LeRobotDataset), holding out episodes 3 and 4:
    lerobot-gcvrl-train-vip --dataset datasets/gcvrl_adroit_door --train-episodes 0 1 2 --output-dir outputs/vip_door
    # with no demos: goal-reaching door episodes made by state interpolation + random-policy episodes
    lerobot-gcvrl-train-vip --synthetic-door 24 --random-episodes 8 --output-dir outputs/vip_door_synth
    # an ensemble of 3 training seeds (members in output_dir/seed_<s>, pooled by output_dir/ensemble.json)
    lerobot-gcvrl-train-vip --dataset datasets/gcvrl_adroit_door --ensemble-seeds 0 1 2 --output-dir outputs/vip_ens
Writes model.safetensors + config.json (load with load_vip_encoder(output_dir)), history.json, loss_curve.png.
"""

from __future__ import annotations

import argparse
import copy
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from lerobot_gcvrl.errors import VideoSourceError
from lerobot_gcvrl.features import IMAGE_KEY
from lerobot_gcvrl.reward_eval.eval_episodes import dataset_episodes
from lerobot_gcvrl.reward_eval.reward_quality import value_order_rho
from lerobot_gcvrl.reward_eval.videos import collect_videos, video_weights
from lerobot_gcvrl.rewards.vip_model import BACKBONES, save_vip_ensemble
from lerobot_gcvrl.rewards.vip_reward import VIPReward
from lerobot_gcvrl.task_table import CAMERAS
from lerobot_gcvrl.rewards.vip_training import VIPTrainingConfig, save_training_run, train_vip


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", "--dataset.root", dest="dataset", action="append", default=[],
                   help="LeRobotDataset root folder (repeatable)")
    p.add_argument("--repo-id", default=None, help="repo id of --dataset (default: local/<folder name>)")
    p.add_argument("--train-episodes", type=int, nargs="*", default=None, help="dataset episodes to train on")
    p.add_argument("--image-key", default=IMAGE_KEY)
    p.add_argument("--synthetic-door", type=int, default=0, help="number of state-interpolated door episodes")
    p.add_argument("--random-episodes", type=int, default=0, help="number of random-policy episodes (env task)")
    p.add_argument("--object-progress", type=int, default=0,
                   help="number of object-progress videos (reward_eval/object_progress.py): the --task object moves "
                        "to its goal while the hand takes random poses of the first --dataset's demos")
    p.add_argument("--redraw", type=float, default=0.5,
                   help="per-frame probability that an object-progress video draws a new demo pose")
    p.add_argument("--task", default="door", help="env task for --random-episodes and --object-progress")
    p.add_argument("--env-image-size", type=int, default=84)
    p.add_argument("--camera", choices=CAMERAS, default=None,
                   help="render every clip through this camera of --task's scene at --env-image-size: dataset "
                        "episodes are re-rendered from their sim states (default: the dataset videos, view_1)")
    p.add_argument("--episode-length", type=int, default=None, help="env-made episodes' length (default: task's)")
    p.add_argument("--append-goal", type=int, default=0,
                   help="append N copies of each successful episode's goal image as its last frames, so VIP learns "
                        "to approach the goal image itself (random-policy episodes get none)")
    p.add_argument("--append-goal-source", choices=("env", "last_frame"), default="env",
                   help="what --append-goal appends: env = the episode's goal image (rendered goal state); "
                        "last_frame = copies of the (possibly --until-success cut) episode's last frame")
    p.add_argument("--until-success", action="store_true",
                   help="cut every --dataset episode after its first success frame (the frames after success are "
                        "post-task motion: on hammer ~90 %% of each demo)")
    p.add_argument("--output-dir", type=Path, required=True)
    defaults = VIPTrainingConfig()
    for name in ("size", "hidden_dim", "image_size", "steps", "batch_size", "num_negatives", "seed", "log_every"):
        p.add_argument(f"--{name.replace('_', '-')}", type=int, default=getattr(defaults, name))
    for name in ("lr", "gamma", "l1weight", "l2weight", "resize_ratio"):
        p.add_argument(f"--{name.replace('_', '-')}", type=float, default=getattr(defaults, name))
    p.add_argument("--backbone", choices=BACKBONES, default=defaults.backbone,
                   help="resnet = ResNet-<size> (VIP's architecture); conv = a small 4-layer convnet, ~15x cheaper")
    p.add_argument("--demo-share", type=float, default=None,
                   help="share of samples drawn from --dataset episodes, the rest from env-made ones "
                        "(default: every video equally likely, as the official trainer)")
    p.add_argument("--ensemble-seeds", type=int, nargs="*", default=None,
                   help="train one member per seed into OUTPUT_DIR/seed_<s> and pool them (ensemble.json)")
    p.add_argument("--ema-decay", type=float, default=defaults.ema_decay,
                   help="Polyak average of the weights that is saved (0 = save the last iterate)")
    p.add_argument("--crop-scale", type=float, nargs=2, default=defaults.crop_scale, help="'0 0' = no augmentation")
    p.add_argument("--val-episodes", type=int, nargs="*", default=None,
                   help="dataset episodes (not trained on) whose value-order rho picks the checkpoint kept")
    p.add_argument("--val-every", type=int, default=25, help="steps between validation checks (--val-episodes)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-threads", type=int, default=None)
    return p


def training_videos(args) -> tuple[list, list[str], int]:
    """reward_eval.videos.collect_videos with this command's options; a source that cannot be made ends the command
    with its message."""
    try:
        return collect_videos(args.dataset, args.repo_id, args.train_episodes, args.image_key, task=args.task,
                              env_image_size=args.env_image_size, camera=args.camera,
                              episode_length=args.episode_length, until_success=args.until_success,
                              append_goal=args.append_goal, append_goal_source=args.append_goal_source,
                              synthetic_door=args.synthetic_door, random_episodes=args.random_episodes,
                              object_progress=args.object_progress, redraw=args.redraw)
    except VideoSourceError as exc:
        raise SystemExit(str(exc)) from None


def _camera(args) -> str:
    return args.camera or "view_1"


def _validation(args, config):
    """eval_fn that scores the encoder on held-out validation demos and remembers the best weights."""
    if not args.val_episodes:
        return None, None
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lazy: lerobot.datasets takes ~0.7 s to import

    if not args.dataset or args.train_episodes is None or set(args.val_episodes) & set(args.train_episodes):
        raise SystemExit("--val-episodes needs --dataset and --train-episodes, and must not overlap them.")
    root = Path(args.dataset[0])
    ds = LeRobotDataset(args.repo_id or f"local/{root.name}", root=root)
    val = dataset_episodes(ds, args.val_episodes, image_key=args.image_key)
    config.eval_every = args.val_every
    selection = {"rho": -np.inf, "call": None, "state": None, "calls": 0}

    def eval_fn(encoder):
        was_training = encoder.training  # VIPReward puts the encoder in eval mode; training must go on after
        rho = float(np.mean([value_order_rho(VIPReward(encoder).values(ep.frames, ep.goal)) for ep in val]))
        encoder.train(was_training)
        if rho > selection["rho"]:
            selection.update(rho=rho, call=selection["calls"], state=copy.deepcopy(encoder.state_dict()))
        selection["calls"] += 1
        return {"val_rho": rho}

    return eval_fn, selection


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    crop = None if args.crop_scale is None or args.crop_scale[0] <= 0 else tuple(args.crop_scale)
    config = VIPTrainingConfig(
        size=args.size, backbone=args.backbone, hidden_dim=args.hidden_dim, image_size=args.image_size,
        resize_ratio=args.resize_ratio,
        steps=args.steps, batch_size=args.batch_size, lr=args.lr, gamma=args.gamma,
        num_negatives=args.num_negatives, l1weight=args.l1weight, l2weight=args.l2weight, crop_scale=crop,
        ema_decay=args.ema_decay if args.ema_decay and args.ema_decay > 0 else None,
        seed=args.seed, device=args.device, num_threads=args.num_threads, log_every=args.log_every,
    )
    videos, sources, n_dataset = training_videos(args)
    try:
        weights = video_weights(len(videos), n_dataset, args.demo_share)
    except VideoSourceError as exc:
        raise SystemExit(str(exc)) from None
    config.extra = {"videos": sources, "demo_share": args.demo_share, "until_success": args.until_success,
                    "append_goal": args.append_goal, "append_goal_source": args.append_goal_source,
                    "object_progress": args.object_progress, "redraw": args.redraw, "camera": _camera(args)}
    print(f"Training VIP {config.encoder_config().name} at {config.image_size} px on {len(videos)} videos "
          f"({sum(len(v) for v in videos)} frames) for {config.steps} steps.")
    if args.ensemble_seeds:
        if args.val_episodes:
            raise SystemExit("--ensemble-seeds and --val-episodes do not combine: an ensemble keeps every member.")
        members = []
        for seed in args.ensemble_seeds:
            result = train_vip(videos, replace(config, seed=seed), video_weights=weights)
            members.append(save_training_run(result, replace(config, seed=seed), args.output_dir / f"seed_{seed}"))
        save_vip_ensemble(args.output_dir, members)
        print(json.dumps({"output_dir": str(args.output_dir), "members": [str(m) for m in members]}))
        return
    eval_fn, selection = _validation(args, config)
    result = train_vip(videos, config, eval_fn=eval_fn, video_weights=weights)
    if selection is not None:  # keep the checkpoint with the best validation rho (training is not monotone)
        selection["step"] = result.evals[selection["call"]]["step"]
        result.encoder.load_state_dict(selection["state"])
        config.extra["selected"] = {"step": selection["step"], "val_rho": selection["rho"],
                                    "val_episodes": args.val_episodes}
        print(f"kept step {selection['step']} (validation rho {selection['rho']:.3f})")
    folder = save_training_run(result, config, args.output_dir)
    print(json.dumps({"output_dir": str(folder), "seconds": round(result.seconds, 1),
                      "loss_first": result.history["loss"][0], "loss_last": result.history["loss"][-1]}))


if __name__ == "__main__":
    main()

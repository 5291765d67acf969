"""lerobot-gcvrl-reward-benchmark: how well does a goal-image reward track true task progress? (issue 11)

Three sub-commands:
    # 1. record the fixed held-out set of a task (expert, BC, random and interrupted-expert episodes on seeds
    #    5000-5002; resumable, one staged file per episode; the expert costs ~1-2 min per episode on one core)
    lerobot-gcvrl-reward-benchmark make-heldout --task door
    # 2. score reward models on it: results/rewards/door.json, door.png, and the table in results/rewards/README.md
    lerobot-gcvrl-reward-benchmark run --task door --model "random-init ResNet-18@64=random18@64" \\
        --model "in-domain VIP=/path/vip_door" --goal env seed_final
    # 3. rebuild the README table from every results/rewards/<task>.json
    lerobot-gcvrl-reward-benchmark table

--model NAME=SOURCE: SOURCE is a load_vip_encoder source; several comma-separated checkpoints, or a folder of
seed_*/ checkpoints, are the training seeds of one reward model (mean and min are reported over them); a random-
init baseline (random18@64, random50) is run once per --random-seeds seed. See lerobot_gcvrl/reward_eval/benchmark.py
for the metrics and lerobot_gcvrl/reward_eval/heldout.py for the held-out set.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
from pathlib import Path

import numpy as np

from lerobot_gcvrl.reward_eval.benchmark import (GOALS, evaluate_model, expand_model_spec, plot_value_vs_progress,
                                                 render_heldout)
from lerobot_gcvrl.reward_eval.heldout import (HELDOUT_SEED0, KINDS, PROGRESS_DEFINITION, load_episodes, make_heldout,
                                               save_episodes, summary)
from lerobot_gcvrl.reward_eval.report import merge_results, update_readme_table
from lerobot_gcvrl.task_table import CAMERAS, TASK_TABLE

RESULTS = Path("results/rewards")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)

    m = sub.add_parser("make-heldout", help="record a task's held-out episodes")
    m.add_argument("--task", choices=list(TASK_TABLE), required=True)
    m.add_argument("--seeds", type=int, nargs="+", default=[HELDOUT_SEED0 + i for i in range(3)],
                   help="env seeds (keep them apart from the demos' and train_vip's seeds)")
    m.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    m.add_argument("--dataset", "--dataset.root", dest="dataset", type=Path, default=None,
                   help="demo dataset for the BC policy (default datasets/gcvrl_adroit_<task>)")
    m.add_argument("--staging", type=Path, default=None,
                   help="one npz per recorded episode, for resuming (default ~/.cache/lerobot_gcvrl/heldout/<task>)")
    m.add_argument("--output", type=Path, default=None, help="default results/rewards/heldout/<task>.npz")
    m.add_argument("--episode-length", type=int, default=None, help="agent steps (default: the task's; for tests)")

    r = sub.add_parser("run", help="score reward models on a task's held-out set")
    r.add_argument("--task", choices=list(TASK_TABLE), required=True)
    r.add_argument("--model", action="append", required=True, help="NAME=SOURCE (repeatable)")
    r.add_argument("--goal", nargs="+", choices=GOALS, default=["env"], help="goal images to score against")
    r.add_argument("--heldout", type=Path, default=None, help="default OUTPUT_DIR/heldout/<task>.npz")
    r.add_argument("--dataset", "--dataset.root", dest="dataset", type=Path, default=None,
                   help="demo dataset for demo_final goals")
    r.add_argument("--image-size", type=int, default=64,
                   help="render size of frames and goals (64 = the CPU configs' env image size; encoders resize)")
    r.add_argument("--camera", choices=CAMERAS, default="view_1",
                   help="camera the held-out frames and goals are rendered through (models trained on that view)")
    r.add_argument("--random-seeds", type=int, nargs="+", default=[0, 1, 2], help="torch seeds of random-init models")
    r.add_argument("--device", default="cpu")
    r.add_argument("--batch-size", type=int, default=64)
    r.add_argument("--output-dir", type=Path, default=RESULTS)
    r.add_argument("--plot", type=Path, default=None, help="default OUTPUT_DIR/<task>.png")
    r.add_argument("--no-readme", action="store_true", help="do not rewrite OUTPUT_DIR/README.md's table")

    t = sub.add_parser("table", help="rebuild the README table from OUTPUT_DIR/*.json")
    t.add_argument("--output-dir", type=Path, default=RESULTS)
    return p


def make_heldout_cmd(args) -> None:
    dataset = args.dataset or Path("datasets") / f"gcvrl_adroit_{args.task}"
    staging = args.staging or Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "lerobot_gcvrl" / "heldout" / args.task
    output = args.output or RESULTS / "heldout" / f"{args.task}.npz"
    episodes = make_heldout(args.task, args.seeds, staging, dataset, tuple(args.kinds),
                            episode_length=args.episode_length)
    meta = {"task": args.task, "seeds": args.seeds, "kinds": args.kinds, "bc_dataset": str(dataset),
            "episode_length": args.episode_length}
    save_episodes(episodes, output, meta)
    rows = summary(episodes)
    print(json.dumps({"output": str(output), "episodes": rows}, indent=1))


def run_cmd(args) -> None:
    heldout = args.heldout or args.output_dir / "heldout" / f"{args.task}.npz"
    if not heldout.exists():
        raise SystemExit(f"No held-out set at {heldout}: run `lerobot-gcvrl-reward-benchmark make-heldout --task "
                         f"{args.task}` first.")
    episodes, meta = load_episodes(heldout)
    if {ep.task for ep in episodes} != {args.task}:
        raise SystemExit(f"{heldout} holds {sorted({ep.task for ep in episodes})} episodes, not {args.task}.")
    dataset = args.dataset or Path("datasets") / f"gcvrl_adroit_{args.task}"
    frames, goals = render_heldout(args.task, episodes, args.image_size, tuple(args.goal), dataset, args.camera)
    results, curves = {}, {}
    for spec in args.model:
        name, sources = expand_model_spec(spec, args.random_seeds)
        res, cur = evaluate_model(sources, episodes, frames, goals, args.device, args.batch_size)
        results[name] = {"sources": [s for s, _ in sources], "camera": args.camera, "goals": res}
        curves[name] = cur
        for g, agg in res.items():
            print(f"{args.task} | {name} | goal {g} | {agg['n_seeds']} seed(s): rho_progress mean "
                  f"{agg['mean']['rho_progress']:.3f} min {agg['min']['rho_progress']:.3f}; AUC(value return) mean "
                  f"{agg['mean']['auc_value_return']:.3f} min {agg['min']['auc_value_return']:.3f}; "
                  f"AUC(delta return) mean {agg['mean']['auc_delta_return']:.3f}")
    args.output_dir.mkdir(parents=True, exist_ok=True)
    ok = int(np.sum([ep.successful for ep in episodes]))
    header = {"task": args.task, "progress": PROGRESS_DEFINITION[args.task],
              "heldout": {"file": str(heldout), "image_size": args.image_size, "seeds": meta.get("seeds"),
                          "n_episodes": len(episodes), "n_successful": ok, "episodes": summary(episodes)}}
    merge_results(args.output_dir / f"{args.task}.json", header, results)
    plot = args.plot or args.output_dir / f"{args.task}.png"
    short = {"door": "door hinge angle (rad)", "hammer": "-(nail to goal) (m)", "pen": "-(angle to target) (rad)"}
    plot_value_vs_progress(args.task, episodes, curves, results, plot, short[args.task])
    if not args.no_readme:
        update_readme_table(args.output_dir / "README.md", args.output_dir)
    print(f"wrote {args.output_dir / (args.task + '.json')} and {plot}")


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    args = build_parser().parse_args(argv)
    if args.command == "make-heldout":
        make_heldout_cmd(args)
    elif args.command == "run":
        run_cmd(args)
    else:
        update_readme_table(args.output_dir / "README.md", args.output_dir)
        print((args.output_dir / "README.md").read_text())


if __name__ == "__main__":
    main()

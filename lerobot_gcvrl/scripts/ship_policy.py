"""`lerobot-gcvrl-ship-policy`: ship a trained checkpoint as `policies/<name>/` with a card, and push it to the hub.

    lerobot-gcvrl-ship-policy <run>/checkpoints/<step>/pretrained_model --name door_d_balanced [--eval-episodes 20]
        [--also-fp32]    # where bf16 is native here: the same seeds again in fp32 (what CPUs without bf16 run)
    lerobot-gcvrl-ship-policy policies/door_d_balanced --push-to-hub --repo-id <user>/gcvrl_door_d_balanced
    lerobot-gcvrl-ship-policy <...>/pretrained_model --name door_d_balanced --push-to-hub --repo-id <user>/<name>

Shipping copies LeRobot's pretrained_model files (config.json, model.safetensors, policy_preprocessor*/
policy_postprocessor* files, train_config.json) into a hidden temp folder beside the destination, evaluates that
copy on held-out seeds (default 200000 + i: training episodes use seeds seed * 1000003 + i and the training loop's
evals 100000 + i, so neither picked this checkpoint), writes the card README.md (task, configuration, agent steps,
seed, success with a Wilson 95 % interval, date, machine, the training command), eval_info.json (per episode),
ship_info.json (the same numbers and the env flags both eval CLIs need) and success_strip.jpg (frames of a
successful episode), then renames the folder into place. A failure at any point leaves no folder (or the previous
one, with --force) behind. Eval videos (>= 224 px, policy view | goal image) go to --eval-dir, outside the repo.

The shipped folder loads in `lerobot-gcvrl-eval --policy.path=policies/<name>` and LeRobot's
`lerobot-eval --policy.path=policies/<name> --env.type=gcvrl_adroit ...` (the card gives both commands).

`--push-to-hub` uploads through LeRobot's own policy push, as `lerobot-train --policy.push_to_hub=true` does:
`policy.push_model_to_hub(train_config)` (config.json, model.safetensors, train_config.json and the card, here
the shipped README.md with LeRobot's card metadata) then `preprocessor.push_to_hub` / `postprocessor.push_to_hub`.
Hub access is checked before anything is copied, evaluated or uploaded: offline (HF_HUB_OFFLINE), logged out or an
unreachable hub is one error and nothing is written, locally or on the hub. The local folder is only read.

The work is lerobot_gcvrl/shipping/'s (checks, eval, strip, card, push); this is its command line.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch
from lerobot.utils.utils import init_logging

from lerobot_gcvrl.errors import GCVRLInputError, ShipError
from lerobot_gcvrl.shipping import HELD_OUT_SEED, check_push, push, ship


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="lerobot-gcvrl-ship-policy", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", type=Path, help="<run>/checkpoints/<step>/pretrained_model (or, with --push-to-hub "
                                             "and no --name, an already shipped policies/<name> folder)")
    p.add_argument("--name", help="folder name under --policies-dir, e.g. door_d_balanced")
    p.add_argument("--policies-dir", type=Path, default=Path("policies"))
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--eval-seed", type=int, default=HELD_OUT_SEED, help="episode i uses seed eval_seed + i")
    p.add_argument("--eval-dir", type=Path, default=None, help="eval videos and JSON (default outputs/ship/<name>)")
    p.add_argument("--videos", type=int, default=None, help="episodes recorded as mp4 (default: all)")
    p.add_argument("--video-size", type=int, default=224, help="px of the eval videos (rendered from the same "
                                                               "states as the policy's view)")
    p.add_argument("--eval-batch", type=int, default=10, help="episodes planned at once (0 = all)")
    p.add_argument("--device", default=None, help="override the policy's device (cpu, cuda)")
    p.add_argument("--train-command", default=None, help="the command that trained it, for the card (default: "
                                                         "found in the sweep's job log)")
    p.add_argument("--machine", default=None, help="machine description for the card (default: this machine)")
    p.add_argument("--force", action="store_true", help="replace an existing policies/<name>")
    p.add_argument("--also-fp32", action="store_true", help="where the eval runs bf16 (native here), evaluate the "
                   "same seeds again in fp32, as CPUs without native bf16 run it; the card tables both")
    p.add_argument("--push-to-hub", action="store_true", help="also push it with LeRobot's policy push")
    p.add_argument("--repo-id", default=None, help="<user or org>/<name> on the hub")
    p.add_argument("--private", action="store_true", help="create the hub repo as private")
    a = p.parse_args(argv)
    try:
        if a.push_to_hub:
            check_push(a.repo_id)
        elif a.repo_id:
            raise ShipError("--repo-id is only used with --push-to-hub.")
        if a.name is None:
            if not a.push_to_hub:
                raise ShipError("Give --name <folder name under policies/> (e.g. --name door_d_balanced).")
            folder = a.source
        else:
            torch_threads()
            folder = ship(a.source, a.name, a.policies_dir, a.eval_episodes, a.eval_seed,
                          a.eval_dir or Path("outputs/ship") / a.name, a.videos, a.video_size, a.eval_batch,
                          a.force, a.device, a.train_command, a.machine, a.also_fp32)
        if a.push_to_hub:
            url = push(folder, a.repo_id, a.private)
            print(f"Pushed {folder} to {url}")
    except (ShipError, GCVRLInputError) as exc:  # the damaged-JSON check is validation's
        print(f"lerobot-gcvrl-ship-policy: error: {exc}", file=sys.stderr, flush=True)
        return 1
    return 0


def torch_threads() -> None:
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1") or 1))


def cli() -> None:
    init_logging()
    sys.exit(main())


if __name__ == "__main__":
    cli()

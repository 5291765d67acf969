"""`lerobot-gcvrl-train`: the method end to end (Algorithm 1), with lerobot-train's flags plus `--online.*`.

    lerobot-gcvrl-train --config_path configs/door/d_balanced.json [--online.agent_steps=...] [--seed=...]
    lerobot-gcvrl-train --config_path <out>/checkpoints/last/pretrained_model/train_config.json --resume=true
"""


import json

from lerobot.configs import parser
from lerobot.utils.utils import init_logging

import lerobot_gcvrl  # noqa: F401  (registers gcvrl_adroit and gcvrl_tdmpc)
from lerobot_gcvrl.online.configuration import GCVRLTrainConfig, check_paths_are_utf8
from lerobot_gcvrl.online.loop import train
from lerobot_gcvrl.cli import run_cli


@parser.wrap()
def train_cli(cfg: GCVRLTrainConfig) -> None:
    summary = train(cfg)
    print(json.dumps(summary, indent=2))


def main() -> None:
    init_logging()
    run_cli("lerobot-gcvrl-train", lambda: (check_paths_are_utf8(), train_cli()))  # before draccus parses them


if __name__ == "__main__":
    main()

"""Every CLI that reads a demo dataset takes it as --dataset.root (LeRobot's spelling, which lerobot-gcvrl-train
has through draccus), so a demo set (e.g. datasets/gcvrl_adroit_door_modem) is chosen the same way everywhere."""

from __future__ import annotations

import pytest

from lerobot_gcvrl.scripts import eval_vip_reward, reward_benchmark, train_vip

ROOT = "datasets/gcvrl_adroit_door_modem"


@pytest.mark.parametrize("flag", ["--dataset", "--dataset.root"])
def test_train_vip_and_eval_vip_reward_take_dataset_root(flag):
    assert train_vip.build_parser().parse_args([flag, ROOT, "--output-dir", "x"]).dataset == [ROOT]
    assert eval_vip_reward.build_parser().parse_args([flag, ROOT]).dataset == ROOT


@pytest.mark.parametrize("command", [["make-heldout", "--task", "door"], ["run", "--task", "door", "--model", "x=y"]])
def test_reward_benchmark_takes_dataset_root(command):
    args = reward_benchmark.build_parser().parse_args([*command, "--dataset.root", ROOT])
    assert str(args.dataset) == ROOT

"""Fixtures for every test folder. The expensive inputs are session-scoped and defined here, once, so that each
pytest process (each xdist worker) builds them once: a fixture imported into several modules would be a separate
fixture in each, built again for each module. Each lives under tmp_path_factory, so workers never share a path."""

from __future__ import annotations

import pytest


@pytest.fixture
def saved_figures():
    """{png name: what the figure drew (tests/figures.describe)} for every figure saved during the test."""
    from tests.figures import record_figures

    sink: dict = {}
    undo = record_figures(sink)
    yield sink
    undo()


@pytest.fixture(scope="session")
def tiny_door_dataset(tmp_path_factory):
    """A tiny real LeRobotDataset of door episodes (with sim states): tests/online/conftest.make_door_dataset."""
    from tests.online.conftest import make_door_dataset

    return make_door_dataset(tmp_path_factory.mktemp("data") / "tiny_door")


@pytest.fixture(scope="session")
def tiny_vip(tmp_path_factory):
    """Tiny VIP weights (ResNet-18, 16-d, 32 px input)."""
    import torch

    from lerobot_gcvrl.rewards.vip_model import VIPEncoder, VIPEncoderConfig, save_vip_encoder
    from tests.online.conftest import IMAGE_SIZE

    torch.manual_seed(0)
    enc = VIPEncoder(VIPEncoderConfig(size=18, hidden_dim=16, input_size=IMAGE_SIZE, resize_ratio=1.0))
    return save_vip_encoder(enc, tmp_path_factory.mktemp("vip") / "tiny_vip")


@pytest.fixture(scope="session")
def door_data(tmp_path_factory):
    """The error tests' own tiny door dataset (tests/test_errors.py, test_errors_cli.py, test_dataset_checks.py):
    read only (a test that damages one damages a copy)."""
    from tests.online.conftest import make_door_dataset

    return make_door_dataset(tmp_path_factory.mktemp("data") / "tiny_door")


@pytest.fixture(scope="session")
def finished_run(door_data, tmp_path_factory):
    """A complete tiny run: checkpoints at 6 and 12 agent steps (last -> 12), an eval at 12, logs. Read only (tests
    copy it before changing anything)."""
    from tests.online.conftest import EPISODE_LENGTH
    from tests.test_errors import gcvrl_train, train_args

    out = tmp_path_factory.mktemp("runs") / "run"
    res = gcvrl_train(train_args(door_data, out, agent_steps=2 * EPISODE_LENGTH, seed_steps=EPISODE_LENGTH,
                                 save_freq=EPISODE_LENGTH, eval_freq=2 * EPISODE_LENGTH))
    assert res.returncode == 0, res.stderr[-4000:]
    return out

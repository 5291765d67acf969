"""Dataset card: first success and action smoothness measured from a written dataset's parquet files."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from lerobot_gcvrl.demos.card import (
    action_smoothness,
    dataset_description,
    demo_stats,
    read_demo_stats,
    refresh_card,
)
from lerobot_gcvrl.demos.features import META_FILE

from tests.demos.conftest import synthetic_episode


def test_action_smoothness_by_hand():
    assert action_smoothness([[0.0, 0.0], [1.0, 0.0], [1.0, -1.0]]) == pytest.approx(0.5)  # (1+0+0+1) / 4
    assert action_smoothness([[0.3, 0.3], [0.3, 0.3]]) == 0.0
    assert action_smoothness([[0.3, 0.3]]) is None
    with pytest.raises(ValueError, match="action_dim"):
        action_smoothness([0.1, 0.2])


def test_demo_stats_by_hand():
    actions = np.array([[0.0], [0.5], [0.5], [1.0], [0.0], [-1.0]])
    success = np.array([False, True, True, False, False, False])
    stats = demo_stats(actions, success, [0, 0, 0, 1, 1, 1])
    assert stats == [
        {"episode_index": 0, "length": 3, "first_success": 2, "action_smoothness": pytest.approx(0.25)},
        {"episode_index": 1, "length": 3, "first_success": None, "action_smoothness": pytest.approx(1.0)},
    ]
    with pytest.raises(ValueError, match="one of each per frame"):
        demo_stats(actions, success[:-1], [0, 0, 0, 1, 1, 1])


def test_card_measures_the_written_dataset(tiny_dataset, tmp_path):
    root = tmp_path / tiny_dataset.name
    shutil.copytree(tiny_dataset, root)
    stats = read_demo_stats(root)
    for seed, s in enumerate(stats):  # the fixture's episodes, seeds 0 and 1
        ep = synthetic_episode(seed=seed)
        assert s["length"] == len(ep) and s["first_success"] == ep.first_success == 4
        assert s["action_smoothness"] == pytest.approx(np.abs(np.diff(ep.action, axis=0)).mean(), rel=1e-6)
    refresh_card(root)
    card = (root / "README.md").read_text()
    assert "mean abs action change |" in card and "## What the demos are like" in card
    for s in stats:
        assert f"| {s['action_smoothness']:.3f} |" in card
    assert "first success at agent steps 4-4 of 6" in card
    assert "MoDem's released human-derived door demos first succeed at agent steps 81-97 of 100" in card


def test_card_refuses_stats_that_contradict_the_metadata(tiny_dataset):
    meta = json.loads((tiny_dataset / META_FILE).read_text())
    stats = read_demo_stats(tiny_dataset)
    stats[1] = {**stats[1], "first_success": 2}
    with pytest.raises(ValueError, match="Episode 1: the metadata says first success at step 4, the data at step 2"):
        dataset_description(meta, stats)
    with pytest.raises(ValueError, match="holds 1 episodes, the metadata 2"):
        dataset_description(meta, stats[:1])
    assert "mean abs action change" not in dataset_description(meta)  # no data, no column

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
        assert s["action_smoothness"] == pytest.approx(np.abs(np.diff(ep.actions, axis=0)).mean(), rel=1e-6)
    refresh_card(root)
    card = (root / "README.md").read_text()
    assert "mean abs action change |" in card and "## What the demos are like" in card
    for s in stats:
        assert f"| {s['action_smoothness']:.3f} |" in card
    assert "first success at agent steps 4-4 of 6" in card
    assert "MoDem's released human-derived door demos (datasets/gcvrl_adroit_door_modem) first succeed at agent steps 81-97 of 100" in card


def test_card_refuses_stats_that_contradict_the_metadata(tiny_dataset):
    meta = json.loads((tiny_dataset / META_FILE).read_text())
    stats = read_demo_stats(tiny_dataset)
    stats[1] = {**stats[1], "first_success": 2}
    with pytest.raises(ValueError, match="Episode 1: the metadata says first success at step 4, the data at step 2"):
        dataset_description(meta, stats)
    with pytest.raises(ValueError, match="holds 1 episodes, the metadata 2"):
        dataset_description(meta, stats[:1])
    assert "mean abs action change" not in dataset_description(meta)  # no data, no column


def _pen_meta(consecutive: bool) -> dict:
    eps = [{"seed": s, "length": 50, "first_success": f, "success_steps": 0 if f is None else 50 - f + 1,
            "final_success": f is not None, "initial_progress": {"pen_dist": 0.0, "pen_orien": dot}}
           for s, f, dot in ((20, 12, 0.5), (21, None, -0.5))]
    meta = {"task": "pen", "fps": 50, "image_size": 32, "camera": "view_1", "success_threshold": "modem",
            "episode_length": 50, "sim_state_layout": [["physics", 5]], "task_description": "pen",
            "source": "mppi_expert", "failed_seeds": [], "episodes": eps,
            "expert": {"horizon": 15, "num_samples": 96, "num_iterations": 1, "noise_std": 0.5, "temperature": 10.0,
                       "num_knots": 4, "noslip_iterations": 0, "discount": 1.0,
                       "cost": {"vel": 0.0, "lin_vel": 0.2, "angle": 3.0}}}
    if consecutive:
        meta.update(consecutive=True, seeds="20-21 (consecutive, every episode kept)", unsuccessful_seeds=[21])
    return meta


def test_pen_card_says_which_target_angles_the_demos_cover():
    text = dataset_description(_pen_meta(consecutive=True))
    assert "need 60-120 degrees of rotation" in text and "1 of 2 beyond 90 degrees" in text
    assert "seed 20: 60 deg (first success at step 12)" in text and "seed 21: 120 deg (never succeeds)" in text
    assert "Seeds 20-21 were recorded consecutively" in text and "seeds [21] never succeed" in text
    assert "- 3 arccos(dot)" in text and "- 0.2 |v_pen,linear|" in text and "|v_pen| " not in text
    assert "Bias of the pen demos" not in text and "abandoned as soon as the pen is dropped" not in text
    old = dataset_description(_pen_meta(consecutive=False))  # the old recordings' card keeps its bias paragraph
    assert "Bias of the pen demos" in old and "only successful episodes are kept" in old


def test_pen_card_says_why_skipped_seeds_failed():
    """A recording that keeps the successful seeds with up to 3 planner tries each: the card gives each skipped
    seed's target (angle, azimuth) and what its tries did, and the tries the kept seeds used."""
    meta = _pen_meta(consecutive=False)
    meta["expert_tries"] = 3
    meta["episodes"][0]["target_direction"] = {"azimuth_deg": -20.0, "elevation_deg": 40.0}
    meta["episodes"][1].update(first_success=30, success_steps=21, final_success=True, expert_try=2,
                               target_direction={"azimuth_deg": -151.4, "elevation_deg": 59.6})
    meta["failed_seeds"] = [22]
    runs = [{"expert_seed": 22 + 100000 * k, "steps": n, "pen_dropped": n < 50} for k, n in enumerate((50, 31, 50))]
    meta["failed_episodes"] = [{"seed": 22, "initial_progress": {"pen_dist": 0.0, "pen_orien": -0.3923},
                                "target_direction": {"azimuth_deg": 132.9, "elevation_deg": 54.8},
                                "failed_tries": runs, "length": 50, "first_success": None}]
    text = dataset_description(meta)
    assert "Skipped seeds (up to 3 planner tries each; target azimuth: " in text
    assert ("seed 22: 113 deg, target azimuth +133 deg (3 tries, never within the success region; pen dropped on "
            "try 2). After success") in text
    assert "Tries used by the kept seeds: seed 20: 1, seed 21: 2." in text
    assert "seed 21: 120 deg, target azimuth -151 deg (first success at step 30)" in text
    assert "1 of 2 beyond 90 degrees" in text and "- failed (skipped) seeds: [22]" in text
    assert "less than about 90 degrees" not in text  # the first recording's bias paragraph is not this one's

"""The shipped demo datasets: 5 full-length episodes per task, loadable offline, states re-render.

Every episode succeeds, except those a consecutive-seed recording lists under `unsuccessful_seeds` (it keeps the
seeds as they come; the card says which failed)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lerobot_gcvrl.demos.episodes import read_sim_states
from lerobot_gcvrl.demos.features import GOAL_KEY, IMAGE_KEY, META_FILE

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
LENGTHS = {"door": 100, "hammer": 125, "pen": 50}


def test_datasets_folder_is_small():
    size = sum(p.stat().st_size for p in DATASETS.rglob("*") if p.is_file())
    assert size < 30e6, f"datasets/ is {size / 1e6:.1f} MB"


@pytest.mark.parametrize("demo_set", ["", "_modem"])  # our expert's demos, MoDem's (imported from their files)
@pytest.mark.parametrize("task", ["door", "hammer", "pen"])
def test_shipped_dataset(task, demo_set, monkeypatch):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    root = DATASETS / f"gcvrl_adroit_{task}{demo_set}"
    assert (root / "meta" / "info.json").is_file(), f"{root} is missing"
    ds = LeRobotDataset(f"lerobot_gcvrl/{root.name}", root=root, video_backend="pyav",
                        delta_timestamps={"action": [0.0, 0.02, 0.04], "next.reward": [0.0, 0.02]})
    assert ds.meta.total_episodes == 5 and ds.fps == 50
    assert len(ds) == 5 * LENGTHS[task]
    meta = json.loads((root / META_FILE).read_text())
    assert len({e.get("seed", e.get("file")) for e in meta["episodes"]}) == 5
    if demo_set == "_modem":  # attribution and license travel with the data
        card = (root / "README.md").read_text()
        assert "license: mit" in card and "facebookresearch/modem" in card and "yangsizhe/MoVie" in card
    table = ds.hf_dataset.with_format("numpy")
    episode = np.asarray(table["episode_index"]).reshape(-1)
    success = np.asarray(table["next.success"]).reshape(-1)
    reward = np.asarray(table["next.reward"]).reshape(-1)
    done = np.asarray(table["next.done"]).reshape(-1)
    np.testing.assert_array_equal(reward, success.astype(np.float32) - 1.0)
    sims, sim_eps = read_sim_states(root)
    np.testing.assert_array_equal(sim_eps, episode)

    env = GoalImageAdroitEnv(task=task, image_size=ds.meta.features[IMAGE_KEY]["shape"][0])
    env.reset(seed=0)
    unsuccessful = set(meta.get("unsuccessful_seeds", []))
    if unsuccessful:
        assert meta.get("consecutive"), "only a consecutive-seed recording may keep unsuccessful episodes"
    for ep in range(5):
        idx = np.flatnonzero(episode == ep)
        assert len(idx) == LENGTHS[task] and done[idx[-1]] and not done[idx[:-1]].any()
        hits = np.flatnonzero(success[idx])
        assert bool(len(hits)) != (meta["episodes"][ep].get("seed") in unsuccessful)
        assert meta["episodes"][ep]["first_success"] == (int(hits[0]) + 1 if len(hits) else None)
        for i in (idx[0], idx[len(idx) // 2]):
            env.set_sim_state(sims[i])
            frame = env._camera.render(env.data).astype(np.float32)
            stored = ds[int(i)][IMAGE_KEY].numpy().transpose(1, 2, 0) * 255
            assert np.abs(frame - stored).mean() < 6.0, f"episode {ep} frame {i}"
        env.set_sim_state(sims[idx[0]])
        goal = env.render_goal_state().astype(np.float32)
        stored_goal = ds[int(idx[0])][GOAL_KEY].numpy().transpose(1, 2, 0) * 255
        assert np.abs(goal - stored_goal).mean() < 6.0
    env.close()


def test_pen_demos_cover_targets_beyond_90_degrees():
    """Issue 16: the pen demos are not only the easy quarter of the task (rotations the expert always solves)."""
    meta = json.loads((DATASETS / "gcvrl_adroit_pen" / META_FILE).read_text())
    dots = np.array([e["initial_progress"]["pen_orien"] for e in meta["episodes"]])  # pen/target axis dot at reset
    angles = np.degrees(np.arccos(np.clip(dots, -1.0, 1.0)))
    assert (angles > 90).sum() >= 2 and angles.max() > 120 and angles.min() < 45, angles
    card = (DATASETS / "gcvrl_adroit_pen" / "README.md").read_text()
    assert f"{int((angles > 90).sum())} of 5 beyond 90 degrees" in card

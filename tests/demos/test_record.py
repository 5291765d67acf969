"""Recording end to end: one short expert episode into a temporary LeRobotDataset, read back; resume; card."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lerobot_gcvrl.demos import record as record_mod
from lerobot_gcvrl.demos.episodes import read_sim_states
from lerobot_gcvrl.demos.features import GOAL_KEY, IMAGE_KEY, META_FILE, SIM_STATE_KEY, STATE_KEY
from lerobot_gcvrl.demos.record import RecordConfig, record_demos

SIZE, STEPS = 32, 4


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    base = tmp_path_factory.mktemp("rec")
    cfg = RecordConfig(task="door", num_episodes=1, root=base / "gcvrl_adroit_door", staging_dir=base / "staging",
                       image_size=SIZE, episode_length=STEPS, require_success=False, progress=False,
                       expert={"num_samples": 4, "horizon": 2})
    return cfg, record_demos(cfg)


def test_recorded_dataset_reads_back(recorded):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    cfg, root = recorded
    ds = LeRobotDataset("lerobot_gcvrl/gcvrl_adroit_door", root=root, video_backend="pyav",
                        delta_timestamps={"action": [0.0, 0.02, 0.04], IMAGE_KEY: [0.0, 0.02]})
    assert ds.meta.total_episodes == 1 and len(ds) == STEPS and ds.fps == 50
    item = ds[STEPS - 1]
    assert item[IMAGE_KEY].shape == (2, 3, SIZE, SIZE) and item[GOAL_KEY].shape == (3, SIZE, SIZE)
    assert item["action"].shape == (3, 28) and item["action_is_pad"].tolist() == [False, True, True]
    assert item[STATE_KEY].shape == (30,) and item[STATE_KEY].dtype.is_floating_point
    assert int(item["episode_index"]) == 0 and bool(item["next.done"])
    assert not bool(ds[0]["next.done"])
    assert item["task"] == "Undo the latch and swing the door open."
    feats = ds.meta.features
    assert feats[SIM_STATE_KEY]["dtype"] == "float64" and feats["next.success"]["dtype"] == "bool"
    table = ds.hf_dataset.with_format("numpy")
    sims, episodes = read_sim_states(root)
    assert sims.dtype == np.float64 and sims.shape == (STEPS, 345) and episodes.tolist() == [0] * STEPS
    staged = np.load(cfg.resolved().staging_dir / "seed_00000.npz")
    np.testing.assert_array_equal(sims, staged["sim_state"])  # bit-exact float64 round trip
    rewards = np.asarray(table["next.reward"]).reshape(-1)
    success = np.asarray(table["next.success"]).reshape(-1)
    np.testing.assert_array_equal(rewards, success.astype(np.float32) - 1.0)
    # The privileged sim state is not a policy input.
    from lerobot.utils.feature_utils import dataset_to_policy_features

    assert SIM_STATE_KEY not in dataset_to_policy_features(feats)


def test_metadata_and_card(recorded):
    cfg, root = recorded
    meta = json.loads((root / META_FILE).read_text())
    assert meta["episodes"][0]["seed"] == 0 and meta["episodes"][0]["length"] == STEPS
    assert meta["expert"]["num_samples"] == 4 and meta["sim_state_layout"][0][0] == "physics"
    card = (root / "README.md").read_text()
    assert card.startswith("---") and "MPPI" in card and "`frame.body_pos` [342:345]" in card
    assert not (root / "images").exists()


def test_rerender_matches_stored_frames(recorded):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv

    _, root = recorded
    ds = LeRobotDataset("lerobot_gcvrl/gcvrl_adroit_door", root=root, video_backend="pyav")
    sims, _ = read_sim_states(root)
    env = GoalImageAdroitEnv(task="door", image_size=SIZE)
    env.reset(seed=0)
    for t in range(STEPS):
        env.set_sim_state(sims[t])
        frame = env._camera.render(env.data).astype(np.float32)
        stored = ds[t][IMAGE_KEY].numpy().transpose(1, 2, 0) * 255
        assert np.abs(frame - stored).mean() < 12.0
    env.close()


def test_resume_skips_staged_episodes(recorded, monkeypatch):
    cfg, _ = recorded

    def boom(*a, **k):
        raise AssertionError("a staged episode was recorded again")

    monkeypatch.setattr(record_mod, "expert_episode", boom)
    root = record_demos(cfg)  # everything is staged: only the dataset is rewritten
    assert (root / "meta" / "info.json").is_file()
    bad = RecordConfig(**{**cfg.__dict__, "expert": {"num_samples": 8, "horizon": 2}})
    with pytest.raises(ValueError, match="other settings"):
        record_demos(bad)


def test_consecutive_seeds_keep_every_episode(tmp_path):
    """--consecutive: exactly seeds start..start+n-1, failures kept (a 4-step door episode never succeeds), each
    failed seed retried with another planner seed up to expert_tries times."""
    cfg = RecordConfig(task="door", num_episodes=2, start_seed=3, consecutive=True, expert_tries=2,
                       root=tmp_path / "gcvrl_adroit_door",
                       staging_dir=tmp_path / "staging", image_size=SIZE, episode_length=STEPS, progress=False,
                       expert={"num_samples": 4, "horizon": 2}, notes=["A note."])
    root = record_demos(cfg)
    meta = json.loads((root / META_FILE).read_text())
    assert [e["seed"] for e in meta["episodes"]] == [3, 4] and meta["unsuccessful_seeds"] == [3, 4]
    assert meta["consecutive"] is True and meta["seeds"].startswith("3-4") and meta["failed_seeds"] == []
    assert meta["notes"] == ["A note."] and meta["expert_tries"] == 2
    assert [(e["expert_try"], e["expert_seed"]) for e in meta["episodes"]] == [(2, 100003), (2, 100004)]
    card = (root / "README.md").read_text()
    assert "Seeds 3-4 were recorded consecutively" in card and "A note." in card
    assert "up to 2 tries" in card and "tries used: seed 3: 2, seed 4: 2" in card


def test_expert_tries_without_consecutive(tmp_path):
    """--expert-tries also applies when only successes are kept: a failed seed is retried with another planner seed
    before it is skipped, and its staged record says what every try did."""
    cfg = RecordConfig(task="door", num_episodes=1, max_attempts=1, expert_tries=2, root=tmp_path / "gcvrl_adroit_door",
                       staging_dir=tmp_path / "staging", image_size=SIZE, episode_length=STEPS, progress=False,
                       expert={"num_samples": 4, "horizon": 2})
    with pytest.raises(RuntimeError, match="Only 0/1 successful door episodes after 1 seeds"):
        record_demos(cfg)  # a 4-step door episode never succeeds
    staged = json.loads((tmp_path / "staging" / "seed_00000.json").read_text())
    assert staged["expert_try"] == 2 and staged["expert_seed"] == 100000
    assert [t["expert_seed"] for t in staged["failed_tries"]] == [0, 100000]
    assert json.loads((tmp_path / "staging" / "settings.json").read_text())["expert_tries"] == 2


def test_start_seed_ignores_earlier_staged_seeds(tmp_path):
    """A staging dir shared by recordings from different start seeds: only seeds from --start-seed on are kept."""
    kw = dict(task="door", num_episodes=1, require_success=False, root=tmp_path / "gcvrl_adroit_door",
              staging_dir=tmp_path / "staging", image_size=SIZE, episode_length=STEPS, progress=False,
              expert={"num_samples": 4, "horizon": 2})
    record_demos(RecordConfig(start_seed=0, **kw))
    root = record_demos(RecordConfig(start_seed=1, **kw))
    assert [e["seed"] for e in json.loads((root / META_FILE).read_text())["episodes"]] == [1]


def test_explicit_seeds_are_recorded_exactly_and_must_succeed(tmp_path):
    """--seeds: exactly the given seeds (a selection rule stated in the card's notes), staged ones reused."""
    kw = dict(task="door", root=tmp_path / "gcvrl_adroit_door", staging_dir=tmp_path / "staging", image_size=SIZE,
              episode_length=STEPS, progress=False, expert={"num_samples": 4, "horizon": 2})
    root = record_demos(RecordConfig(seeds=[2, 0], require_success=False, notes=["Seeds by rule X."], **kw))
    meta = json.loads((root / META_FILE).read_text())
    assert [e["seed"] for e in meta["episodes"]] == [0, 2] and meta["seeds"].startswith("0, 2")
    assert sorted(p.name for p in (tmp_path / "staging").glob("seed_*")) == ["seed_00000.npz", "seed_00002.npz"]
    with pytest.raises(RuntimeError, match=r"Only 0/1 successful door episodes from seeds \[5\]"):
        record_demos(RecordConfig(seeds=[5], **kw))  # a 4-step door episode never succeeds
    with pytest.raises(ValueError, match="distinct seeds"):
        RecordConfig(seeds=[1, 1], **kw).resolved()


def test_execution_noise_perturbs_the_expert_and_stores_what_was_executed(tmp_path):
    """DART-style demos: the env executes expert action + noise; the stored actions replay the stored states exactly
    (every transition is what the simulator did), and the setting is part of the staging settings."""
    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
    from lerobot_gcvrl.envs.rollout import Keep, rollout
    from lerobot_gcvrl.experts.mppi import MPPIConfig, MPPIExpert

    env = GoalImageAdroitEnv(task="door", image_size=SIZE, episode_length=STEPS)
    expert = MPPIExpert("door", MPPIConfig.for_task("door", num_samples=4, horizon=2))
    plain = record_mod.expert_episode(env, expert, seed=3)
    noisy = record_mod.expert_episode(env, expert, seed=3, execution_noise=0.2)
    again = record_mod.expert_episode(env, expert, seed=3, execution_noise=0.2)
    np.testing.assert_array_equal(noisy.actions, again.actions)  # seeded: the same demo twice
    step = np.abs(noisy.actions - plain.actions)
    assert step.mean() > 0.05 and np.all(np.abs(noisy.actions) <= 1.0)
    it = iter(noisy.actions)
    replay = rollout(env, lambda o: next(it), seed=3, keep=Keep(frames=False, states=False, sim_states=True))
    np.testing.assert_array_equal(replay.sim_states[:STEPS], noisy.sim_states)
    env.close()
    cfg = RecordConfig(task="door", num_episodes=1, max_attempts=1, execution_noise=0.1, require_success=False,
                       root=tmp_path / "gcvrl_adroit_door", staging_dir=tmp_path / "staging", image_size=SIZE,
                       episode_length=STEPS, progress=False, expert={"num_samples": 4, "horizon": 2})
    root = record_demos(cfg)
    assert json.loads((tmp_path / "staging" / "settings.json").read_text())["execution_noise"] == 0.1
    assert "plus Gaussian noise of std 0.1" in (root / "README.md").read_text()
    with pytest.raises(ValueError, match="execution_noise must be >= 0"):
        RecordConfig(execution_noise=-0.1).resolved()

"""Reward benchmark (issue 11): held-out episodes from the real env, re-rendering, metrics, CLI outputs."""

import json

import mujoco
import numpy as np
import pytest
import torch

import lerobot_gcvrl  # noqa: F401  (MUJOCO_GL before mujoco renders)
from lerobot_gcvrl.reward_eval.benchmark import (
    GOALS,
    SUMMARY_KEYS,
    aggregate,
    episode_metrics,
    expand_model_spec,
    final_goal_frame,
    pair_accuracy,
    render_heldout,
    roc_auc,
)
from lerobot_gcvrl.reward_eval.heldout import (
    HeldoutEpisode,
    _fields,
    _snapshot,
    heldout_episode,
    interrupt_step,
    load_episodes,
    partial_episode,
    random_actor,
    render_episode,
    save_episodes,
    true_progress,
)
from lerobot_gcvrl.reward_eval.report import results_table, update_readme_table
from lerobot_gcvrl.rewards.vip_model import VIPEncoder, VIPEncoderConfig
from lerobot_gcvrl.rewards.vip_reward import VIPReward

SIZE, LENGTH = 32, 6


class PixelEncoder(VIPEncoder):
    """phi(s) = the frame's pixels at 16 px: V = -pixel distance to the goal image (no learning involved)."""

    def __init__(self):
        super().__init__(VIPEncoderConfig(size=18, hidden_dim=16 * 16 * 3, input_size=16, resize_ratio=1.0))

    def forward(self, x):
        return x.flatten(1)


def opening_door_episode(env, seed: int) -> HeldoutEpisode:
    """The real door env put through states whose hinge goes 0 -> 1.57 (latch turned), hand at its reset pose."""
    env.reset(seed=seed)
    hinge = int(env.model.jnt_qposadr[mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_JOINT, "door_hinge")])
    latch = int(env.model.jnt_qposadr[mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_JOINT, "latch")])
    qpos, mocap, success, progress = [], [], [], []
    for k in range(LENGTH + 1):
        env.data.qpos[hinge] = 1.57 * k / LENGTH
        env.data.qpos[latch] = min(1.0, 2.0 * k / LENGTH)
        mujoco.mj_forward(env.model, env.data)
        q, m = _snapshot(env)
        qpos.append(q)
        mocap.append(m)
        measured = env.task_progress()
        success.append(k > 0 and env.spec_task.success(measured, {"door_hinge": 1.0, "nail": 0.02}))
        progress.append(true_progress("door", measured))
    return HeldoutEpisode("door", "expert", seed, np.stack(qpos), np.stack(mocap), _fields(env),
                          np.zeros((LENGTH, env.action_space.shape[0]), np.float32), np.array(success),
                          np.array(progress))


@pytest.fixture(scope="module")
def door():
    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv

    env = GoalImageAdroitEnv(task="door", image_size=SIZE, episode_length=LENGTH)
    seen = []

    def actor(e, t):  # remember what the env showed before each action
        seen.append(e._frame.copy())
        return random_actor(e, 5000)(e, t)

    rand = heldout_episode(env, 5000, actor, "random")
    seen.append(env._frame.copy())
    zero = heldout_episode(env, 5000, lambda e, t: np.zeros(e.action_space.shape), "random")
    opening = opening_door_episode(env, 5000)
    yield env, [opening, rand, zero], np.stack(seen)
    env.close()


def test_roc_auc_known_values():
    assert roc_auc([3, 4], [1, 2]) == 1.0
    assert roc_auc([1, 2], [3, 4]) == 0.0
    assert roc_auc([1, 3], [2]) == 0.5
    assert roc_auc([2, 2], [2]) == 0.5  # ties count one half
    assert roc_auc([5, 1, 4], [3, 2]) == pytest.approx(4 / 6)
    assert np.isnan(roc_auc([1.0], []))


def test_stored_states_rerender_to_the_frames_the_env_showed(door, tmp_path):
    env, episodes, seen = door
    rand = episodes[1]
    assert len(rand) == LENGTH + 1 and rand.actions.shape == (LENGTH, 28)
    np.testing.assert_array_equal(render_episode(env, rand), seen)  # bit-exact re-rendering from qpos + mocap
    save_episodes(episodes, tmp_path / "door.npz", {"seeds": [5000]})
    loaded, meta = load_episodes(tmp_path / "door.npz")
    assert meta == {"seeds": [5000]} and [e.kind for e in loaded] == [e.kind for e in episodes]
    for a, b in zip(loaded, episodes):
        np.testing.assert_array_equal(a.qpos, b.qpos)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.success, b.success)
    np.testing.assert_array_equal(render_episode(env, loaded[1]), seen)


def test_partial_episode_replays_the_prefix_exactly(door):
    env, episodes, _ = door
    rand = episodes[1]
    rand.kind = "expert"  # stands in for an expert episode: partial_episode only replays its actions
    try:
        part = partial_episode(env, rand, "zero")
    finally:
        rand.kind = "random"
    k = part.info["interrupted_at"]
    assert part.info["replay_exact"] and 1 <= k <= LENGTH - 1
    np.testing.assert_array_equal(part.qpos[: k + 1], rand.qpos[: k + 1])
    assert np.all(part.actions[k:] == 0) and not np.array_equal(part.qpos[-1], rand.qpos[-1])
    ep = HeldoutEpisode("door", "expert", 0, rand.qpos, rand.mocap, rand.fields, rand.actions,
                        np.array([0, 0, 1, 1, 1, 1, 1], bool), rand.progress)
    draws = {interrupt_step(ep, np.random.default_rng(s)) for s in range(200)}
    assert draws == {1, 2, 3, 4}  # 1..min(L-1, 2 x first success = 4)


def test_metrics_of_an_oracle_and_an_anti_oracle(door):
    _, episodes, _ = door
    opening, rand, zero = episodes
    assert opening.successful and not rand.successful and not zero.successful
    assert opening.progress[-1] == pytest.approx(1.57) and opening.first_success == 4  # 1.57 * 4/6 >= 1.0
    good = episode_metrics([ep.progress for ep in episodes], episodes)
    assert good["rho_progress"] == pytest.approx(1.0)
    assert good["auc_value_return"] == 1.0 and good["auc_delta_return"] == 1.0 and good["pair_accuracy"] == 1.0
    assert good["n_successful"] == 1 and good["n_failed"] == 2 and good["n_frames"] == 3 * (LENGTH + 1)
    bad = episode_metrics([-ep.progress for ep in episodes], episodes)
    assert bad["rho_progress"] == pytest.approx(-1.0) and bad["auc_value_return"] == 0.0
    assert bad["pair_accuracy"] == 0.0
    agg = aggregate([good, bad])
    assert agg["n_seeds"] == 2 and agg["mean"]["rho_progress"] == pytest.approx(0.0)
    assert agg["min"]["rho_progress"] == pytest.approx(-1.0) and agg["min"]["auc_value_return"] == 0.0
    with pytest.raises(ValueError, match="values for"):
        episode_metrics([ep.progress[:-1] for ep in episodes], episodes)


def test_pixel_distance_to_the_env_goal_tracks_the_door(door):
    """Real frames and real goal images: V = -pixel distance to the rendered open-door goal rises as the door opens,
    and the episode that opens it has the best return (a reward that ignores the door would fail this). Pooled over
    these few frames rho is ~0: random actions nudge the hinge by 0.01 rad while moving the hand away from the
    goal's pose, which is what the pooled metric is meant to catch."""
    env, episodes, _ = door
    frames, goals = render_heldout("door", episodes, SIZE, ("env", "seed_final"))
    assert frames[0].shape == (LENGTH + 1, SIZE, SIZE, 3) and goals["env"][0].shape == (SIZE, SIZE, 3)
    reward = VIPReward(PixelEncoder())
    values = [reward.values(f, g) for f, g in zip(frames, goals["env"])]
    # the opening episode ends at the goal image and gets nearer overall (not step by step: the latch and the
    # first degrees of the door move the handle away from where the goal shows it)
    assert values[0][-1] == pytest.approx(0.0, abs=1e-5) and values[0][-1] > values[0][0] + 5
    assert episode_metrics(values[:1], episodes[:1])["rho_progress"] > 0.8
    m = episode_metrics(values, episodes)
    assert m["auc_value_return"] == 1.0 and m["auc_delta_return"] == 1.0  # the door-opening episode ranks first
    # seed_final: the final frame of the seed's expert episode (here the opened door), shared by its seed's episodes
    np.testing.assert_array_equal(goals["seed_final"][0], frames[0][-1])
    np.testing.assert_array_equal(goals["seed_final"][1], frames[0][-1])
    # a random-init network is no such reward: its numbers must differ from the pixel oracle's
    torch.manual_seed(0)
    from lerobot_gcvrl.rewards.vip_model import load_vip_encoder

    rnd = VIPReward(load_vip_encoder("random18@64"))
    m_rnd = episode_metrics([rnd.values(f, g) for f, g in zip(frames, goals["env"])], episodes)
    assert m_rnd["rho_progress"] != pytest.approx(m["rho_progress"], abs=1e-3)


def test_pair_accuracy_ignores_near_ties():
    progress = np.array([0.0, 0.01, 0.005, 1.0, 1.5])
    noisy = np.array([3.0, 1.0, 2.0, 4.0, 5.0])  # wrong order inside the ~0 cluster only
    assert pair_accuracy(noisy, progress, 0.1) == 1.0
    assert pair_accuracy(noisy, progress, 0.0) < 1.0
    assert pair_accuracy(np.zeros(5), progress, 0.1) == 0.5  # a constant reward orders nothing
    assert np.isnan(pair_accuracy(noisy, np.zeros(5), 0.1))


def test_final_goal_frame_prefers_success():
    frames = np.arange(4)[:, None, None, None] * np.ones((1, 2, 2, 3), np.uint8)
    ep = lambda s: HeldoutEpisode("pen", "expert", 0, np.zeros((4, 1)), np.zeros((4, 7)), np.zeros(4),  # noqa: E731
                                  np.zeros((3, 1)), np.array(s, bool), np.zeros(4))
    assert final_goal_frame(ep([0, 1, 1, 1]), frames)[0, 0, 0] == 3
    assert final_goal_frame(ep([0, 1, 1, 0]), frames)[0, 0, 0] == 2  # last success frame, not the drifted end
    with pytest.raises(ValueError, match="never succeeded"):
        final_goal_frame(ep([0, 0, 0, 0]), frames)


def test_expand_model_spec(tmp_path):
    assert expand_model_spec("r=random18@64", [0, 1, 2]) == ("r", [("random18@64", 0), ("random18@64", 1), ("random18@64", 2)])
    assert expand_model_spec("m=a,b", [0]) == ("m", [("a", 0), ("b", 0)])
    for s in (10, 2, 1):
        (tmp_path / f"seed_{s}").mkdir()
    assert [p for p, _ in expand_model_spec(f"m={tmp_path}", [0])[1]] == [str(tmp_path / f"seed_{s}") for s in (1, 2, 10)]
    with pytest.raises(ValueError, match="NAME=SOURCE"):
        expand_model_spec("no-name", [0])
    assert set(GOALS) == {"env", "demo_final", "seed_final"}


def test_cli_make_heldout_run_and_table(tmp_path, saved_figures):
    """The whole CLI on a tiny held-out set (3-step episodes): files, merge of a second model, README table."""
    from lerobot_gcvrl.scripts.reward_benchmark import main

    out = tmp_path / "rewards"
    main(["make-heldout", "--task", "door", "--seeds", "5000", "--kinds", "expert", "random", "partial_zero",
          "--episode-length", "3", "--staging", str(tmp_path / "staging"), "--output", str(out / "heldout" / "door.npz")])
    episodes, meta = load_episodes(out / "heldout" / "door.npz")
    assert [e.kind for e in episodes] == ["expert", "random", "partial_zero"] and meta["seeds"] == [5000]
    assert all(len(e) == 4 for e in episodes)
    run = ["run", "--task", "door", "--goal", "env", "demo_final", "--image-size", "32", "--output-dir", str(out)]
    main(run + ["--model", "rand18=random18@64", "--random-seeds", "0", "1"])
    first_figure = saved_figures["door.png"]
    main(run + ["--model", "rand18b=random18@64", "--random-seeds", "3"])
    data = json.loads((out / "door.json").read_text())
    assert set(data["models"]) == {"rand18", "rand18b"}
    assert data["models"]["rand18"]["camera"] == "view_1"  # --camera's default, kept with each model's rows
    res = data["models"]["rand18"]["goals"]
    assert set(res) == {"env", "demo_final"} and res["env"]["n_seeds"] == 2
    seeds = res["env"]["per_seed"]
    assert [s["torch_seed"] for s in seeds] == [0, 1] and seeds[0]["rho_progress"] != seeds[1]["rho_progress"]
    assert res["env"]["min"]["rho_progress"] == pytest.approx(min(s["rho_progress"] for s in seeds), abs=1e-4)
    assert res["env"]["mean"]["auc_value_return"] is None  # no successful episode in 3 steps: AUC undefined
    assert data["heldout"]["n_episodes"] == 3 and data["progress"].startswith("door hinge")
    assert (out / "door.png").is_file()
    # One panel per (model, goal) of the run: V(s; g) of the first seed against true progress, a scatter per kind.
    assert first_figure["suptitle"] == "door: VIP value against true progress on the held-out set"
    panels = first_figure["axes"]
    assert len(panels) == 2
    for ax, goal in zip(panels, ("env", "demo_final")):
        seed0 = {k: "nan" if v is None else f"{v:.2f}"  # (the JSON holds an undefined metric as null)
                 for k, v in data["models"]["rand18"]["goals"][goal]["per_seed"][0].items() if k in SUMMARY_KEYS}
        assert ax["title"] == (f"rand18\ngoal {goal}: rho {seed0['rho_progress']}, pairs {seed0['pair_accuracy']}, "
                               f"AUC {seed0['auc_value_return']} (seed 1/2)")
        assert ax["xlabel"] == "door hinge angle (rad)"
        assert [c["label"] for c in ax["collections"]] == ["expert", "random", "partial_zero"]
        for c, ep in zip(ax["collections"], episodes):
            assert c["x"] == pytest.approx(np.asarray(ep.progress, float).tolist()) and len(c["y"]) == len(ep)
    assert [ax["ylabel"] for ax in panels] == ["V(s; g)", ""]
    assert panels[0]["legend"] == ["expert", "random", "partial_zero"]
    (second,) = saved_figures["door.png"]["axes"][:1]  # the second run draws its own model only
    assert second["title"].startswith("rand18b\ngoal env:") and len(saved_figures["door.png"]["axes"]) == 2
    table = (out / "README.md").read_text()
    assert "| door | rand18 | env | 2 |" in table and "| door | rand18b | demo_final | 1 |" in table
    # the table is replaced between its markers, not appended again
    (out / "README.md").write_text("# notes\n\nkeep me\n\n" + table.split("\n\n", 1)[1] + "\nafter\n")
    update_readme_table(out / "README.md", out)
    text = (out / "README.md").read_text()
    assert text.count("| door | rand18 | env |") == 1 and "keep me" in text and "after" in text
    assert results_table(out).count("\n") == 1 + 4  # header, separator, 2 models x 2 goals

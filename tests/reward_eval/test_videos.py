"""train_vip's data options (reward_eval/videos.py): --until-success, --append-goal-source, --camera."""

import numpy as np

from lerobot_gcvrl.scripts.train_vip import build_parser, training_videos


def _videos(*extra):
    args = build_parser().parse_args(["--dataset", "datasets/gcvrl_adroit_door", "--repo-id",
                                      "lerobot_gcvrl/gcvrl_adroit_door", "--train-episodes", "0", "3",
                                      "--output-dir", "unused", *extra])
    return training_videos(args)[0]


def test_until_success_cuts_each_demo_at_its_first_success_frame():
    import pyarrow.parquet as pq
    from pathlib import Path

    table = pq.read_table(sorted(Path("datasets/gcvrl_adroit_door/data").rglob("*.parquet"))[0],
                          columns=["episode_index", "next.success"])
    ep = table["episode_index"].to_numpy()
    succ = np.asarray(table["next.success"].to_pylist()).reshape(len(ep), -1)[:, 0]
    whole = _videos()
    cut = _videos("--until-success")
    for v_whole, v_cut, e in zip(whole, cut, (0, 3)):
        first = int(np.argmax(succ[ep == e])) + 1  # next.success of row t is the success of frame t + 1
        assert len(v_whole) == int((ep == e).sum()) and len(v_cut) == first + 1 < len(v_whole)
        np.testing.assert_array_equal(v_cut, v_whole[: first + 1])
    # the demos' first successes differ (door ep 0 at agent step 40, ep 3 at 79): so do the cut lengths
    assert len(cut[0]) != len(cut[1])


def test_append_goal_source():
    env_goal = _videos("--until-success", "--append-goal", "2")
    last = _videos("--until-success", "--append-goal", "2", "--append-goal-source", "last_frame")
    cut = _videos("--until-success")
    for g, lf, c in zip(env_goal, last, cut):
        assert len(g) == len(lf) == len(c) + 2
        np.testing.assert_array_equal(lf[-2:], np.stack([c[-1], c[-1]]))
        assert not np.array_equal(g[-1], c[-1])  # the env goal image (door open, hand at reset) is another image
        np.testing.assert_array_equal(g[-1], g[-2])


def test_camera_rerenders_the_demos_from_their_sim_states_through_that_camera():
    """--camera nail_view: hammer demos re-rendered at --env-image-size through the board camera (their videos are
    view_1); the clip's first frame is what the env shows at that demo's reset."""
    import json

    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv

    def hammer(*extra):
        args = build_parser().parse_args(["--dataset", "datasets/gcvrl_adroit_hammer", "--repo-id",
                                          "lerobot_gcvrl/gcvrl_adroit_hammer", "--task", "hammer",
                                          "--train-episodes", "1", "--env-image-size", "32",
                                          "--output-dir", "unused", *extra])
        return training_videos(args)[0]

    (nail,), (view_1,) = hammer("--camera", "nail_view"), hammer("--camera", "view_1")
    assert nail.shape == view_1.shape == (125, 32, 32, 3) and nail.dtype == np.uint8
    assert not np.array_equal(nail, view_1)
    seed = json.load(open("datasets/gcvrl_adroit_hammer/meta/gcvrl_demos.json"))["episodes"][1]["seed"]
    env = GoalImageAdroitEnv(task="hammer", image_size=32, camera="nail_view")
    obs, _ = env.reset(seed=seed)
    np.testing.assert_array_equal(nail[0], obs["pixels"]["image"])
    env.close()


def test_rerendering_needs_stored_sim_states():
    from types import SimpleNamespace

    import pytest

    from lerobot_gcvrl.reward_eval.eval_episodes import dataset_episodes

    videos_only = SimpleNamespace(repo_id="local/videos_only", meta=SimpleNamespace(features={"action": {}}))
    with pytest.raises(ValueError, match="cannot be re-rendered through camera 'nail_view'"):
        dataset_episodes(videos_only, env=SimpleNamespace(camera_name="nail_view"))

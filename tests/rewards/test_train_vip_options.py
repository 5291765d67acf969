"""train_vip's data options for issue 11: --until-success and --append-goal-source, on the shipped door demos."""

import numpy as np

from lerobot_gcvrl.scripts.train_vip import build_parser, collect_videos


def _videos(*extra):
    args = build_parser().parse_args(["--dataset", "datasets/gcvrl_adroit_door", "--repo-id",
                                      "lerobot_gcvrl/gcvrl_adroit_door", "--train-episodes", "0", "3",
                                      "--output-dir", "unused", *extra])
    return collect_videos(args)[0]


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

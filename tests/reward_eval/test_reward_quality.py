import numpy as np
import pytest

from lerobot_gcvrl.reward_eval.reward_quality import (
    Clip,
    evaluate_reward_quality,
    format_table,
    plot_value_curves,
    rankdata,
    spearman_rho,
    value_order_rho,
)
from lerobot_gcvrl.rewards.vip_reward import VIPReward
from tests.rewards.test_vip_reward import MeanColourEncoder, _grey


def test_rankdata_averages_ties():
    np.testing.assert_allclose(rankdata([10, 20, 20, 5, 30]), [2, 3.5, 3.5, 1, 5])
    np.testing.assert_allclose(rankdata([1, 1, 1]), [2, 2, 2])


def test_spearman_matches_pearson_of_ranks_and_known_values():
    assert spearman_rho([1, 2, 3, 4], [10, 20, 25, 100]) == pytest.approx(1.0)
    assert spearman_rho([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    # d = rank differences (0, 0, 1, -1, 0): rho = 1 - 6 * 2 / (5 * 24) = 0.9
    assert spearman_rho([1, 2, 3, 4, 5], [1, 2, 4, 3, 5]) == pytest.approx(0.9)
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=50), rng.normal(size=50)
    y[::5] = y[0]  # ties
    expected = np.corrcoef(rankdata(x), rankdata(y))[0, 1]
    assert spearman_rho(x, y) == pytest.approx(expected)
    assert np.isnan(spearman_rho([1, 1, 1], [1, 2, 3]))
    assert value_order_rho(np.array([-5.0, -4.0, -4.5, -1.0])) == pytest.approx(0.8)
    with pytest.raises(ValueError, match="equal length"):
        spearman_rho([1, 2], [1, 2, 3])


def test_quality_of_a_reward_that_tracks_progress(tmp_path, saved_figures):
    goal = np.full((16, 16, 3), 255, np.uint8)
    successful = [Clip(_grey([0, 60, 120, 200, 250]), goal, np.array([0, 0, 0, 1, 1], bool))]
    random_policy = [Clip(_grey([10, 30, 20, 0]), goal)]
    q = evaluate_reward_quality(VIPReward(MeanColourEncoder()), successful, random_policy)
    assert q.rho_mean == pytest.approx(1.0)
    assert q.gap > 0 and q.gap_z > 1
    assert q.success_value_mean > q.random_value_mean
    table = format_table({"mean colour": q.row()}, "synthetic")
    assert "| mean colour | synthetic | 1.000" in table
    curve = q.success_curves[0]
    path = plot_value_curves({"a": curve, "b": -curve}, tmp_path / "v.png", successful[0].success)
    assert path.is_file()
    panel_a, panel_b = saved_figures["v.png"]["axes"]  # one panel per model, V(s_t; g) against t
    for ax, name, v, rho in ((panel_a, "a", curve, "1.00"), (panel_b, "b", -curve, "-1.00")):
        (drawn,) = ax["lines"]
        assert drawn["x"] == [0, 1, 2, 3, 4] and drawn["y"] == pytest.approx(v.tolist())
        assert ax["title"] == f"{name}\nrho={rho}" and ax["xlabel"] == "t (agent step)"
        (shade,) = ax["collections"]  # the success frames (t = 3, 4), over the curve's range
        assert (shade["xmin"], shade["xmax"], shade["ymin"], shade["ymax"]) == pytest.approx((3, 4, v.min(), v.max()))
    assert (panel_a["ylabel"], panel_b["ylabel"]) == ("V(s_t; g)", "")
    assert saved_figures["v.png"]["suptitle"] == "V(s_t; g) along one held-out episode"
    with pytest.raises(ValueError, match="no success frame"):
        evaluate_reward_quality(VIPReward(MeanColourEncoder()), [Clip(_grey([0, 1]), goal, np.zeros(2, bool))], [])

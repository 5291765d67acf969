"""Fig. 3 aggregation: mean over seeds and the Student-t 95 % interval, and the plot CLI."""

import csv

import numpy as np
import pytest

from lerobot_gcvrl.scripts.plot_results import main
from lerobot_gcvrl.stats import mean_ci95, t95


def test_mean_and_ci95_over_four_seeds():
    curves = [{0: 0.0, 10: v} for v in (10.0, 20.0, 30.0, 40.0)]
    steps, mean, half = mean_ci95(curves)
    assert steps == [0, 10] and mean == pytest.approx([0.0, 25.0])
    assert half[1] == pytest.approx(3.182 * np.std([10, 20, 30, 40], ddof=1) / 2)
    assert t95(3) == 3.182 and t95(40) == 1.96


def test_plot_cli_draws_the_seed_means_and_their_cis(tmp_path, saved_figures):
    for cfg in ("a", "d"):
        for seed in range(3):
            run = tmp_path / f"door_{cfg}_s{seed}"
            run.mkdir()
            with open(run / "eval_log.csv", "w", newline="") as f:
                w = csv.DictWriter(f, ["step", "success_rate"])
                w.writeheader()
                for step in (0, 500, 1000):
                    w.writerow({"step": step, "success_rate": (step / 1000) * (0.5 if cfg == "d" else 0.1) + 0.01 * seed})
    out = tmp_path / "fig3.png"
    main(["--group", f"(a)={tmp_path}/door_a_s*", "--group", f"(d)={tmp_path}/door_d_s*", "--out", str(out),
          "--title", "door"])
    assert out.is_file()
    (ax,) = saved_figures["fig3.png"]["axes"]
    assert (ax["title"], ax["xlabel"], ax["ylabel"]) == ("door", "agent steps", "eval success (%)")
    assert ax["legend"] == ["(a) (n=3)", "(d) (n=3)"]
    # mean over the seeds' 0, 1, 2 % offsets (+1), in %; the CI is Student-t over 3 seeds of std 1
    half = 4.303 / np.sqrt(3)
    assert len(ax["collections"]) == 2  # one shaded CI per configuration
    for (label, slope), fill in zip((("(a) (n=3)", 10), ("(d) (n=3)", 50)), ax["collections"]):
        line = next(ln for ln in ax["lines"] if ln["label"] == label)
        assert line["x"] == [0, 500, 1000] and line["y"] == pytest.approx([1, 1 + slope / 2, 1 + slope])
        assert (fill["ymin"], fill["ymax"]) == pytest.approx((1 - half, 1 + slope + half))
    with pytest.raises(SystemExit, match="No run folder"):
        main(["--group", f"(b)={tmp_path}/none_*", "--out", str(out)])
    # Gathered eval logs (results/fig3/<task>/<config>/seed_<n>.csv) are read as they are; other files are not.
    out.unlink()
    saved_figures.clear()
    main(["--group", f"(a)={tmp_path}/door_a_s*/eval_log.csv", "--out", str(out)])
    assert out.is_file()
    (ax,) = saved_figures["fig3.png"]["axes"]
    assert [(ln["label"], ln["y"]) for ln in ax["lines"]] == [("(a) (n=3)", pytest.approx([1, 6, 11]))]
    with pytest.raises(SystemExit, match="No run folder"):
        main(["--group", f"(a)={tmp_path}/fig3.png", "--out", str(tmp_path / "other.png")])

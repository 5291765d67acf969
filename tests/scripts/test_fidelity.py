"""lerobot-gcvrl-fidelity: run eval logs -> env-step CSVs, the table against TD-MPC's published curves, the figure."""

from __future__ import annotations

import csv
import json

import pytest

from lerobot_gcvrl.fidelity import read_reference
from lerobot_gcvrl.scripts.fidelity import REFERENCE, main
from tests.figures import line


def fake_run(root, task, seed, repeat, returns):
    run = root / task / f"seed_{seed}"
    (run / "checkpoints/000100/pretrained_model").mkdir(parents=True)
    (run / "checkpoints/000100/pretrained_model/train_config.json").write_text(
        json.dumps({"env": {"type": "dmc", "task": task, "action_repeat": repeat}}))
    with open(run / "eval_log.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "wall_s", "phase", "success_rate", "avg_return", "avg_dense_return", "n_episodes"])
        for step, ret in returns.items():
            w.writerow([step, 1.0, "step", 0.0, ret, ret, 10])


def test_reference_is_tdmpcs_published_mean():
    ref = read_reference(REFERENCE / "tdmpc_cartpole-swingup.csv")
    assert len(ref.seeds) == 5 and sum(ref.at(60_000)) / 5 == 824.8


def test_gather_table_and_figure(tmp_path, capsys, saved_figures):
    runs, out = tmp_path / "runs", tmp_path / "out"
    fake_run(runs, "cartpole-swingup", 1, 8, {5000: 600.0, 7500: 800.0})  # agent steps -> 40K, 60K env steps
    fake_run(runs, "cartpole-swingup", 2, 8, {5000: 500.0, 7500: 700.0})
    fake_run(runs, "reacher-easy", 1, 4, {10000: 600.0})
    main(["--runs", str(runs), "--out", str(out), "--table-to", str(tmp_path / "t.md")])
    rows = list(csv.DictReader(open(out / "cartpole-swingup" / "seed_1.csv")))
    assert [(int(r["env_step"]), float(r["return"])) for r in rows] == [(40000, 600.0), (60000, 800.0)]
    text = (tmp_path / "t.md").read_text()
    assert "| cartpole-swingup | ours | - | 550 (500-600, n=2) | 750 (700-800, n=2) | - |" in text
    assert "cartpole-swingup at 60K: ours 750 (n=2) vs bar 742 (90 % of TD-MPC's 825): met" in text
    assert "reacher-easy at 40K: ours 600 (n=1) vs bar 639 (90 % of TD-MPC's 710): NOT met" in text
    assert "cartpole-swingup at 100K: not reached yet" in text
    assert (out / "fidelity.png").is_file()
    # One panel per reference task: TD-MPC's published mean, ours (mean over seeds, per-seed range shaded) and the
    # 90 % bar at the judged points, all in K env steps.
    figure = saved_figures["fidelity.png"]
    assert figure["suptitle"] == "mean and per-seed range; red: the 90 % bar"
    cartpole, reacher = figure["axes"]
    for ax, task, ours, bars in ((cartpole, "cartpole-swingup", "ours (2 seeds)", (60, 100)),
                                 (reacher, "reacher-easy", "ours (1 seed)", (40,))):
        assert (ax["title"], ax["xlabel"], ax["ylabel"], ax["ylim"]) == (task, "env steps (K)", "episode return",
                                                                         [0, 1000])
        assert ax["legend"] == ["TD-MPC (published, 5 seeds)", ours]
        ref = read_reference(REFERENCE / f"tdmpc_{task}.csv")
        published = line(figure, figure["axes"].index(ax), "TD-MPC")
        steps = [s for s in ref.steps() if ref.at(s)]
        assert published["x"] == [s / 1000 for s in steps]
        assert published["y"] == pytest.approx([sum(ref.at(s)) / 5 for s in steps])
        marks = [ln for ln in ax["lines"] if ln["label"].startswith("_")]
        assert [(m["x"], m["y"]) for m in marks] == [([k], [pytest.approx(0.9 * sum(ref.at(1000 * k)) / 5)])
                                                     for k in bars]
    mine = line(figure, 0, "ours")
    assert (mine["x"], mine["y"]) == ([40, 60], [550, 750])  # seeds 1 and 2 at 40K and 60K env steps
    ranges = [(c["xmin"], c["xmax"], c["ymin"], c["ymax"]) for c in cartpole["collections"]]
    assert (40, 60, 500, 800) in ranges  # ours: the per-seed range
    assert (line(figure, 1, "ours")["x"], line(figure, 1, "ours")["y"]) == ([40], [600])

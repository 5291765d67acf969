"""lerobot-gcvrl-fidelity: run eval logs -> env-step CSVs, the table against TD-MPC's published curves, the figure."""

from __future__ import annotations

import csv
import json

from lerobot_gcvrl.fidelity import read_reference
from lerobot_gcvrl.scripts.fidelity import REFERENCE, main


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


def test_gather_table_and_figure(tmp_path, capsys):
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
    assert (out / "fidelity.png").stat().st_size > 10_000

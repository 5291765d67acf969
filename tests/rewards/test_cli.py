import json

import numpy as np
import pytest

import lerobot_gcvrl  # noqa: F401  (MUJOCO_GL before mujoco)
from lerobot_gcvrl.reward_eval.reward_quality import value_order_rho
from lerobot_gcvrl.rewards.vip_model import load_vip_encoder
from lerobot_gcvrl.scripts import eval_vip_reward, train_vip


def test_train_then_eval_cli_on_env_made_door_episodes(tmp_path, saved_figures):
    out = tmp_path / "vip"
    train_vip.main([
        "--synthetic-door", "2", "--random-episodes", "1", "--env-image-size", "32", "--episode-length", "12",
        "--append-goal", "2", "--image-size", "32", "--hidden-dim", "16", "--steps", "3", "--batch-size", "4", "--log-every", "1",
        "--num-threads", "1", "--output-dir", str(out),
    ])
    assert (out / "loss_curve.png").is_file() and load_vip_encoder(out).config.input_size == 32
    res = tmp_path / "results"
    eval_vip_reward.main([
        "--synthetic-door", "2", "--random-episodes", "1", "--env-image-size", "32", "--episode-length", "12",
        "--model", f"in-domain={out}", "--output-dir", str(res), "--tag", "t", "--goal", "last_frame",
    ])
    report = json.loads((res / "reward_quality_t.json").read_text())
    assert set(report["models"]) == {"in-domain"} and "rho" in report["models"]["in-domain"]
    assert (res / "value_curves_t.png").is_file()
    # one panel per model: V(s_t; g) along the first successful episode, whose rho the report lists first
    figure = saved_figures["value_curves_t.png"]
    (ax,) = figure["axes"]
    (curve,) = ax["lines"]
    rho = report["models"]["in-domain"]["rho_per_episode"][0]
    assert curve["x"] == list(range(len(curve["y"]))) and len(curve["y"]) >= 12
    assert value_order_rho(np.array(curve["y"])) == pytest.approx(rho, abs=1e-6)
    assert ax["title"] == f"in-domain\nrho={rho:.2f}"
    assert (ax["xlabel"], ax["ylabel"]) == ("t (agent step)", "V(s_t; g)")
    assert figure["suptitle"].startswith("V(s_t; g) along ")
    assert "| in-domain | t |" in (res / "reward_quality_t.md").read_text()


def test_train_vip_keeps_the_checkpoint_with_the_best_validation_rho(tmp_path):
    """--val-episodes scores held-out demos every --val-every steps and saves the best-scoring weights."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "datasets" / "gcvrl_adroit_door"
    out = tmp_path / "vip"
    train_vip.main([
        "--dataset", str(root), "--repo-id", "lerobot_gcvrl/gcvrl_adroit_door", "--train-episodes", "0",
        "--val-episodes", "1", "--val-every", "2", "--image-size", "32", "--hidden-dim", "16", "--steps", "4",
        "--batch-size", "4", "--log-every", "1", "--num-threads", "1", "--output-dir", str(out),
    ])
    config = json.loads((out / "config.json").read_text())
    selected = config["extra"]["training"]["extra"]["selected"]
    history = json.loads((out / "history.json").read_text())
    assert selected["step"] in (0, 2, 4) and selected["val_episodes"] == [1]
    evals = history["evals"]
    assert [e["step"] for e in evals] == [0, 2, 4]
    assert selected["val_rho"] == max(e["val_rho"] for e in evals)  # the saved weights are the best seen
    import pytest

    with pytest.raises(SystemExit, match="overlap"):
        train_vip.main(["--dataset", str(root), "--train-episodes", "0", "--val-episodes", "0",
                        "--steps", "1", "--output-dir", str(tmp_path / "bad")])


def test_train_vip_ensemble_seeds_then_eval(tmp_path):
    """--ensemble-seeds trains one member per seed and the folder loads as one pooled reward model."""
    from lerobot_gcvrl.rewards.vip_model import VIPEnsemble

    out = tmp_path / "ens"
    common = ["--synthetic-door", "2", "--env-image-size", "32", "--episode-length", "12", "--image-size", "32",
              "--hidden-dim", "16", "--steps", "2", "--batch-size", "4", "--num-threads", "1"]
    train_vip.main([*common, "--ensemble-seeds", "0", "1", "--output-dir", str(out)])
    ens = load_vip_encoder(out)
    assert isinstance(ens, VIPEnsemble) and len(ens.members) == 2
    seeds = [json.loads((out / f"seed_{s}" / "config.json").read_text())["extra"]["training"]["seed"] for s in (0, 1)]
    assert seeds == [0, 1]
    # different seeds give different members
    w0, w1 = (m.state_dict()["convnet.fc.weight"] for m in ens.members)
    assert not (w0 == w1).all()
    res = tmp_path / "results"
    eval_vip_reward.main(["--synthetic-door", "1", "--random-episodes", "1", "--env-image-size", "32",
                          "--episode-length", "12", "--model", f"ensemble={out}", "--output-dir", str(res),
                          "--tag", "e"])
    assert "rho" in json.loads((res / "reward_quality_e.json").read_text())["models"]["ensemble"]

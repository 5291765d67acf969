import json

import lerobot_gcvrl  # noqa: F401  (MUJOCO_GL before mujoco)
from lerobot_gcvrl.rewards.vip_model import load_vip_encoder
from lerobot_gcvrl.scripts import eval_vip_reward, train_vip


def test_train_then_eval_cli_on_env_made_door_episodes(tmp_path):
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
    assert (res / "value_curves_t.png").stat().st_size > 1000
    assert "| in-domain | t |" in (res / "reward_quality_t.md").read_text()

"""Issue 36, item 11: `lerobot-gcvrl-eval` takes the env options a checkpoint was trained with (train_config.json, or
ship_info.json) where no --env.* flag gives one, and prints what it took and what the command line overrode."""

from __future__ import annotations

import json

from tests.test_errors import BIN, run
from tests.test_errors_cli import DOOR_POLICY


def test_11_eval_takes_the_env_options_from_the_checkpoint(tmp_path):
    out = tmp_path / "eval"
    res = run([BIN / "lerobot-gcvrl-eval", f"--policy.path={DOOR_POLICY}", "--env.task=door", "--episodes=1",
               "--videos=0", "--env.episode_length=5", f"--output_dir={out}"])
    assert res.returncode == 0, res.stderr[-4000:]
    assert f"env options from {DOOR_POLICY / 'train_config.json'}: --env.image_size=64" in res.stdout
    assert "overridden on the command line: --env.episode_length=5 (checkpoint: 100)" in res.stdout
    info = json.loads((out / "eval_info.json").read_text())
    assert [ep["length"] for ep in info["episodes"]] == [5]

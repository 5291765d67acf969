"""Issue 36 (second round), items 1 and 7: datasets with NaN/inf or out-of-range actions and truncated videos are
refused at load by the dataset check (lerobot-gcvrl-train and, through the policy's hook, lerobot-train), naming the
file (and episode and frame); both eval CLIs refuse a non-finite checkpoint; without --dataset.root offline, the
check says to pass it. Real LeRobotDatasets (mp4 videos) made in a temp dir, real CLIs.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.online.conftest import EPISODE_LENGTH, IMAGE_SIZE
from tests.test_errors import (
    BIN,
    gcvrl_train,
    run,
    snapshot,
    train_args,
)
from tests.test_errors_cli import error_line, lerobot_train


def copy_of(root: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "data"
    shutil.copytree(root, dst)
    return dst


def set_actions(root: Path, rows: list[int], dim: int, value: float) -> Path:
    """Rewrite the data parquet with action[dim] = value at the given dataset rows (episodes are EPISODE_LENGTH)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = root / "data" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(path)
    actions = np.stack(table.column("action").to_numpy(zero_copy_only=False)).astype(np.float32)
    actions[rows, dim] = value
    column = pa.FixedSizeListArray.from_arrays(pa.array(actions.ravel()), actions.shape[1])
    pq.write_table(table.set_column(table.schema.get_field_index("action"), "action", column), path)
    return path


def truncate_video(root: Path, keep: float = 0.6) -> Path:
    video = root / "videos" / "observation.images.image" / "chunk-000" / "file-000.mp4"
    data = video.read_bytes()
    video.write_bytes(data[: int(len(data) * keep)])  # the moov atom is at the front: it still opens
    return video


# ------------------------------------------------------------------------------------------------ 1. actions
@pytest.mark.parametrize("value, kind", [(float("nan"), "NaN/inf"), (float("inf"), "NaN/inf"),
                                         (5.0, "outside [-1, 1]"), (-1.01, "outside [-1, 1]")])
def test_1_bad_actions_are_refused_at_load_naming_file_episode_and_frame(door_data, tmp_path, value, kind):
    from lerobot_gcvrl.errors import DatasetError
    from lerobot_gcvrl.validation import check_dataset_root

    root = copy_of(door_data, tmp_path)
    path = set_actions(root, [EPISODE_LENGTH + 2, EPISODE_LENGTH + 3], 3, value)  # episode 1, frames 2 and 3
    with pytest.raises(DatasetError) as err:
        check_dataset_root(root)
    msg = str(err.value)
    assert msg.startswith(f"{path}: episode 1, frame 2 has action[3] = ") and f"have actions {kind}" in msg
    assert "2 frames in 1 episode(s)" in msg
    set_actions(root, [EPISODE_LENGTH + 2, EPISODE_LENGTH + 3], 3, 1.0 + 1e-7)  # float round-off of a clamp: fine
    assert check_dataset_root(root) is not None


@pytest.mark.parametrize("cli, value", [("lerobot-train", float("nan")), ("lerobot-gcvrl-train", 5.0)])
def test_1_both_train_clis_refuse_bad_actions_before_training(door_data, tmp_path, cli, value):
    root = copy_of(door_data, tmp_path)
    path = set_actions(root, [3], 0, value)
    before, out = snapshot(root), tmp_path / "run"
    if cli == "lerobot-train":
        res = lerobot_train(root, out)
        error_line(res, cli, "DatasetError", f"{path}: episode 0, frame 3 has action[0] = nan")
    else:
        res = gcvrl_train(train_args(root, out, agent_steps=EPISODE_LENGTH))
        error_line(res, cli, f"{path}: episode 0, frame 3 has action[0] = 5", "outside [-1, 1]")
    assert not out.exists() and snapshot(root) == before


def test_1_both_eval_clis_refuse_a_non_finite_checkpoint(finished_run, tmp_path):
    from safetensors.torch import load_file, save_file

    ckpt = tmp_path / "pretrained_model"
    shutil.copytree(finished_run / "checkpoints" / "last" / "pretrained_model", ckpt)
    weights = load_file(ckpt / "model.safetensors")
    name = sorted(k for k, v in weights.items() if v.is_floating_point())[0]
    weights[name][..., 0] = float("nan")  # what a diverged lerobot-train run saved
    save_file(weights, ckpt / "model.safetensors")
    before = snapshot(ckpt)
    env = ["--env.task=door", f"--env.image_size={IMAGE_SIZE}", f"--env.episode_length={EPISODE_LENGTH}"]
    res = run([sys.executable, "-m", "lerobot_gcvrl.scripts.eval", f"--policy.path={ckpt}", *env, "--episodes=1",
               f"--output_dir={tmp_path / 'eval1'}"])
    error_line(res, "lerobot-gcvrl-eval", f"{ckpt / 'model.safetensors'}: holds non-finite weights")
    res = run([BIN / "lerobot-eval", f"--policy.path={ckpt}", "--env.type=gcvrl_adroit", *env,
               "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={tmp_path / 'eval2'}"])
    error_line(res, "lerobot-eval", "DamagedCheckpointError", "holds non-finite weights", "Evaluate an earlier")
    assert not (tmp_path / "eval1").exists() and not (tmp_path / "eval2").exists() and snapshot(ckpt) == before


# ------------------------------------------------------------------------------------------------ 7. videos
def test_7_a_truncated_video_is_named_by_the_dataset_check(door_data, tmp_path):
    from lerobot_gcvrl.errors import DatasetError
    from lerobot_gcvrl.validation import check_dataset_root

    root = copy_of(door_data, tmp_path)
    video = truncate_video(root)
    with pytest.raises(DatasetError, match="is truncated: it holds [0-9]+ frames .*need 12"):
        check_dataset_root(root)
    before, out = snapshot(root), tmp_path / "run"
    res = lerobot_train(root, out)  # before: a decoder RuntimeError at step 1 naming no file
    error_line(res, "lerobot-train", "DatasetError", f"{video} is truncated", "(its header lists 12)")
    assert not out.exists() and snapshot(root) == before


# ------------------------------------------------------------------------------------------------ 10. offline
@pytest.mark.parametrize("cli", ["lerobot-gcvrl-train", "lerobot-train"])
def test_10_no_dataset_root_offline_says_to_pass_it(door_data, tmp_path, cli):
    out = tmp_path / "run"
    args = [a for a in train_args(door_data, out, agent_steps=EPISODE_LENGTH) if not a.startswith("--dataset.root")]
    if cli == "lerobot-train":
        args = [a for a in args if not a.startswith("--online.")] + ["--steps=2", "--num_workers=0"]
    res = run([BIN / cli, *args])
    line = error_line(res, cli, "offline (HF_HUB_OFFLINE=1)", "Pass --dataset.root=")
    assert "OfflineModeIsEnabled" not in line and not out.exists()

"""Issue 14: every bad input and fault gets one clear error and loses nothing.

One test (or parametrised test) per item, each running the real CLI (`lerobot-gcvrl-train`, `lerobot-gcvrl-eval`,
LeRobot's `lerobot-train` / `lerobot-eval`) or API on a bad input made in a temp dir, asserting the message and that
nothing was written or lost. Real MuJoCo, real LeRobotDatasets with mp4 videos, tiny sizes.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from tests.online.conftest import EPISODE_LENGTH, IMAGE_SIZE
from tests.online.test_train_loop import TINY_POLICY, cli_args

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
NO_VIP = dict(use_vip_reward=False, bc_pretrain=False, demo_schedule="none")


def run(cmd: list[str], timeout: int = 400) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, env=ENV)


def gcvrl_train(args: list[str]) -> subprocess.CompletedProcess:
    return run([sys.executable, "-m", "lerobot_gcvrl.scripts.train", *args])


def train_args(dataset, out, **online) -> list[str]:
    return cli_args(dataset, out, "unused-vip-path", **{**NO_VIP, **online})


def snapshot(root: Path) -> dict[str, str]:
    """Every file (content hash) and link (target) under root: to show nothing was written, changed or lost."""
    snap = {}
    for p in sorted(Path(root).rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            snap[rel] = "-> " + os.readlink(p)
        elif p.is_file():
            snap[rel] = hashlib.sha1(p.read_bytes()).hexdigest()
    return snap


def one_clear_error(res: subprocess.CompletedProcess, *needles: str) -> str:
    """rc != 0, the message holds every needle, and our CLIs print it alone (no traceback)."""
    assert res.returncode != 0, res.stdout[-2000:] + res.stderr[-2000:]
    for needle in needles:
        assert needle in res.stderr, f"{needle!r} not in:\n{res.stderr[-3000:]}"
    return res.stderr


def csv_steps(path: Path) -> list[int]:
    return [int(r["step"]) for r in csv.DictReader(open(path))]


@pytest.fixture(scope="module")
def hammer_data(tmp_path_factory):
    """A copy of the shipped hammer demos (real 224 px LeRobotDataset)."""
    dst = tmp_path_factory.mktemp("data") / "gcvrl_adroit_hammer"
    shutil.copytree(REPO / "datasets" / "gcvrl_adroit_hammer", dst)
    return dst


@pytest.fixture
def run_copy(finished_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished_run, out, symlinks=True)
    return out


def resume_args(out: Path, checkpoint: str = "last", **flags) -> list[str]:
    return [f"--config_path={out}/checkpoints/{checkpoint}/pretrained_model/train_config.json", "--resume=true",
            f"--output_dir={out}", *(f"--{k}={v}" for k, v in flags.items())]


# ------------------------------------------------------------------------------------------------ 1. divergence
@pytest.mark.parametrize("bc", [False, True], ids=["tdmpc", "bc"])
def test_1_diverged_training_stops_at_once_and_keeps_the_last_good_checkpoint(door_data, tmp_path, bc):
    from safetensors.torch import load_file

    out = tmp_path / "run"
    # Seeding (no updates) until step 12 gives a good checkpoint at 6; the first update then diverges.
    online = dict(agent_steps=4 * EPISODE_LENGTH, seed_steps=2 * EPISODE_LENGTH, save_freq=EPISODE_LENGTH,
                  eval_freq=100)
    if bc:  # BC on: it diverges in phase 1 (before, it failed later with "Action contains NaN" from the env)
        online.update(bc_pretrain=True, bc_steps=3, demo_schedule="linear", demo_share_steps=20)
    res = gcvrl_train(train_args(door_data, out, **online) + ["--policy.optimizer_lr=1e6"])
    err = one_clear_error(res, "Training diverged: non-finite loss", "at gradient update",
                          "bc phase" if bc else "tdmpc phase", "--policy.optimizer_lr")
    assert "Traceback" not in err
    assert not (out / "summary.json").exists()
    ckpts = out / "checkpoints"
    if bc:  # it diverged before the first checkpoint: none was written
        assert not ckpts.exists() or not [p for p in ckpts.iterdir() if p.name.isdigit()]
        return
    assert sorted(p.name for p in ckpts.iterdir()) == ["000006", "last"]
    assert os.readlink(ckpts / "last") == "000006"
    weights = load_file(ckpts / "last" / "pretrained_model" / "model.safetensors")
    assert all(bool(np.isfinite(v.float().numpy()).all()) for v in weights.values())


def test_1_a_checkpoint_with_non_finite_weights_is_never_written(finished_run, tmp_path):
    import torch

    import lerobot_gcvrl  # noqa: F401
    from lerobot_gcvrl.errors import NonFiniteCheckpointError
    from lerobot_gcvrl.online.checkpoint import save_online_checkpoint
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    policy = GCVRLTDMPCPolicy.from_pretrained(finished_run / "checkpoints" / "last" / "pretrained_model")
    optimizer = torch.optim.Adam(policy.parameters())
    with torch.no_grad():
        next(policy.parameters())[0].fill_(float("nan"))
    with pytest.raises(NonFiniteCheckpointError, match="NaN/inf"):
        save_online_checkpoint(tmp_path, 18, 24, None, policy, optimizer, None, None, None, None, {"step": 18})
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------------------ 2. wrong task
def test_2_wrong_task_dataset_is_refused_before_training_gcvrl_train(hammer_data, tmp_path):
    before = snapshot(hammer_data)
    out = tmp_path / "run"
    res = gcvrl_train(train_args(hammer_data, out, agent_steps=EPISODE_LENGTH))
    one_clear_error(res, "holds hammer data", "--env.task=door", "observation.state has shape (36,)",
                    "(30,) in the door env")
    assert not out.exists() and snapshot(hammer_data) == before


@pytest.mark.parametrize("case", ["task", "image_size"])
def test_2_lerobot_train_checks_dataset_env_and_policy_features_first(door_data, hammer_data, tmp_path, case):
    data, env = (hammer_data, ["--env.task=door", "--env.image_size=224"]) if case == "task" else \
        (door_data, ["--env.task=door"])  # 32 px data, the env's default 84 px
    before = snapshot(data)
    out = tmp_path / "train"
    res = run([BIN / "lerobot-train", *TINY_POLICY, "--dataset.repo_id=local/x", f"--dataset.root={data}",
               "--env.type=gcvrl_adroit", *env, "--steps=2", "--batch_size=2", "--num_workers=0",
               f"--output_dir={out}"])
    if case == "task":
        one_clear_error(res, "FeatureMismatchError", "holds hammer data", "action has shape (26,) in the dataset")
    else:
        one_clear_error(res, "FeatureMismatchError", "observation.images.image has shape (32, 32, 3) in the dataset",
                        "--env.image_size=32")
    assert not out.exists() and snapshot(data) == before


# ------------------------------------------------------------------------------------------------ 3. datasets
def _damage(root: Path, case: str) -> tuple[Path, str]:
    if case == "missing root":
        return root / "nope", "does not exist"
    if case == "deleted video":
        video = root / "videos" / "observation.images.goal" / "chunk-000" / "file-000.mp4"
        video.unlink()
        return video, "is missing (video of feature 'observation.images.goal')"
    if case == "truncated parquet":
        data = root / "data" / "chunk-000" / "file-000.parquet"
        data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
        return data, "is damaged (unreadable parquet"
    info = root / "meta" / "info.json"
    info.write_text(info.read_text()[:50])
    return info, "is damaged (not valid JSON"


@pytest.mark.parametrize("case", ["missing root", "deleted video", "truncated parquet", "broken info.json"])
def test_3_missing_or_damaged_dataset_names_the_file(door_data, tmp_path, case):
    root = tmp_path / "data"
    shutil.copytree(door_data, root)
    bad, message = _damage(root, case)
    dataset = root / "nope" if case == "missing root" else root
    before = snapshot(root)
    out = tmp_path / "run"
    res = gcvrl_train(train_args(dataset, out, agent_steps=EPISODE_LENGTH))
    err = one_clear_error(res, str(bad), message)
    assert "OfflineModeIsEnabled" not in err and "DatasetGenerationError" not in err and "Traceback" not in err
    assert not out.exists() and snapshot(root) == before


@pytest.mark.parametrize("case", ["missing root", "deleted video"])
def test_3_lerobot_train_checks_the_local_dataset_first(door_data, tmp_path, case):
    root = tmp_path / "data"
    shutil.copytree(door_data, root)
    bad, message = _damage(root, case)
    dataset = root / "nope" if case == "missing root" else root
    out = tmp_path / "train"
    res = run([BIN / "lerobot-train", *TINY_POLICY, "--dataset.repo_id=local/x", f"--dataset.root={dataset}",
               "--env.type=gcvrl_adroit", "--env.task=door", f"--env.image_size={IMAGE_SIZE}", "--steps=2",
               "--batch_size=2", "--num_workers=0", f"--output_dir={out}"])
    err = one_clear_error(res, "DatasetError", str(bad), message)
    assert "OfflineModeIsEnabled" not in err and not out.exists()


# ------------------------------------------------------------------------------------------------ 4. other env settings
def test_4_resume_with_another_image_size_is_one_clear_error(run_copy):
    before = snapshot(run_copy)
    res = gcvrl_train(resume_args(run_copy, **{"online.agent_steps": 3 * EPISODE_LENGTH, "env.image_size": 48}))
    err = one_clear_error(res, "was trained on other inputs", "observation.images.image: trained (3, 32, 32), "
                          "env gives (3, 48, 48)", "--env.image_size=32")
    assert "Traceback" not in err and snapshot(run_copy) == before


def test_4_lerobot_eval_with_another_image_size_is_one_clear_error(finished_run, tmp_path):
    out = tmp_path / "eval"
    res = run([BIN / "lerobot-eval", f"--policy.path={finished_run}/checkpoints/last/pretrained_model",
               "--env.type=gcvrl_adroit", "--env.task=door", "--env.image_size=48",
               f"--env.episode_length={EPISODE_LENGTH}", "--eval.n_episodes=1", "--eval.batch_size=1",
               f"--output_dir={out}"])
    one_clear_error(res, "FeatureMismatchError", "trained (3, 32, 32), env gives (3, 48, 48)", "--env.image_size=32")
    assert not out.exists()


# ------------------------------------------------------------------------------------------------ 5. checkpoints
def test_5_damaged_last_checkpoint_resumes_from_the_previous_complete_one(run_copy):
    model = run_copy / "checkpoints" / "000012" / "pretrained_model" / "model.safetensors"
    model.write_bytes(model.read_bytes()[:1000])  # truncated, e.g. the disk filled up
    good = snapshot(run_copy / "checkpoints" / "000006")
    # keep_buffers=3: with the default 2, checkpoint 18 would rightly prune 6's buffer (test below)
    res = gcvrl_train(resume_args(run_copy, **{"online.agent_steps": 3 * EPISODE_LENGTH, "online.keep_buffers": 3}))
    assert res.returncode == 0, res.stderr[-4000:]
    assert "model.safetensors: not a readable safetensors file" in res.stderr
    assert "Resuming from the previous complete checkpoint" in res.stderr and "000006 (step 6)" in res.stderr
    assert snapshot(run_copy / "checkpoints" / "000006") == good  # the good checkpoint is untouched
    assert csv_steps(run_copy / "train_log.csv") == [6, 12, 18]  # 12 redone once, not twice
    assert os.readlink(run_copy / "checkpoints" / "last") == "000018"


def test_5_damaged_buffer_without_an_earlier_checkpoint_names_the_file(run_copy):
    buffer = run_copy / "checkpoints" / "000006" / "training_state" / "online_buffer.npz"
    buffer.write_bytes(buffer.read_bytes()[:2000])
    before = snapshot(run_copy)
    res = gcvrl_train(resume_args(run_copy, "000006", **{"online.agent_steps": 3 * EPISODE_LENGTH}))
    one_clear_error(res, f"{buffer}: not a readable .npz", "No earlier complete checkpoint")
    assert snapshot(run_copy) == before


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_5_old_checkpoints_lose_their_buffer_and_say_so(run_copy):
    """online.keep_buffers (default 2): a third checkpoint deletes the oldest one's buffer (15 GB each at paper
    scale); that checkpoint still loads for evaluation, and resuming from it is one clear error, not a silent restart
    with an empty buffer."""
    ckpts = run_copy / "checkpoints"
    res = gcvrl_train(resume_args(run_copy, **{"online.agent_steps": 3 * EPISODE_LENGTH}))
    assert res.returncode == 0, res.stderr[-4000:]
    state = {p.name: sorted(f.name for f in (p / "training_state").iterdir() if f.name.startswith("online_buffer"))
             for p in sorted(ckpts.glob("0*"))}
    assert state == {"000006": ["online_buffer.pruned"], "000012": ["online_buffer.npz"],
                     "000018": ["online_buffer.npz"]}
    assert "online.keep_buffers" in (ckpts / "000006" / "training_state" / "online_buffer.pruned").read_text()
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    GCVRLTDMPCPolicy.from_pretrained(ckpts / "000006" / "pretrained_model")  # still an evaluable policy
    before = snapshot(run_copy)
    res = gcvrl_train(resume_args(run_copy, "000006", **{"online.agent_steps": 4 * EPISODE_LENGTH}))
    one_clear_error(res, "online_buffer.pruned: its online buffer was deleted to save disk",
                    f"resume from a newer checkpoint, e.g. {ckpts / 'last'}")
    assert snapshot(run_copy) == before


# ------------------------------------------------------------------------------------------------ 6. output dir
@pytest.mark.slow  # a long CLI run: `make test-all`
def test_6_a_failed_start_leaves_no_output_dir_and_an_empty_one_is_accepted(door_data, hammer_data, tmp_path):
    out = tmp_path / "run"
    bad = gcvrl_train(train_args(hammer_data, out, agent_steps=EPISODE_LENGTH))  # wrong dataset: fails early
    assert bad.returncode != 0 and not out.exists()
    out.mkdir()  # what older versions left behind
    res = gcvrl_train(train_args(door_data, out, agent_steps=EPISODE_LENGTH, seed_steps=0, eval_freq=100))
    assert res.returncode == 0, res.stderr[-4000:]
    assert (out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


# ------------------------------------------------------------------------------------------------ 7. log rows
def test_7_resume_drops_log_rows_beyond_the_checkpoint(run_copy):
    # A kill after the step-12 logs were written but before checkpoint 12 was renamed into place leaves this:
    ckpts = run_copy / "checkpoints"
    shutil.rmtree(ckpts / "000012")
    (ckpts / "last").unlink()
    (ckpts / "last").symlink_to("000006")
    assert csv_steps(run_copy / "train_log.csv") == [6, 12] and csv_steps(run_copy / "eval_log.csv") == [12]
    res = gcvrl_train(resume_args(run_copy, **{"online.agent_steps": 2 * EPISODE_LENGTH}))
    assert res.returncode == 0, res.stderr[-4000:]
    assert csv_steps(run_copy / "train_log.csv") == [6, 12]
    assert csv_steps(run_copy / "eval_log.csv") == [12]
    assert json.loads((run_copy / "summary.json").read_text())["agent_steps"] == 2 * EPISODE_LENGTH


# ------------------------------------------------------------------------------------------------ 8. goal images
def _png_header_only(path: Path, width: int, height: int) -> Path:
    """A PNG that declares width x height but holds no pixels: enough for PIL's decompression-bomb check."""
    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b""))
    return path


def test_8_goal_images_are_converted_correctly_or_refused(tmp_path, caplog):
    from PIL import Image

    import lerobot_gcvrl  # noqa: F401
    from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv, load_goal_image

    # 16-bit grayscale: scaled to 8 bits, not clipped to 255
    gray16 = tmp_path / "gray16.png"
    Image.fromarray(np.full((32, 32), 129 * 257, np.uint16)).save(gray16)
    assert Image.open(gray16).mode == "I;16"
    assert np.abs(load_goal_image(gray16, 32).astype(int) - 129).max() <= 1
    rgb16 = np.full((32, 32, 3), 40000, np.uint16)
    assert (load_goal_image(rgb16, 32) == round(40000 / 257)).all()
    # RGBA: transparent pixels are black, not their stored colour; opaque ones keep it
    rgba = np.zeros((32, 32, 4), np.uint8)
    rgba[..., 0], rgba[:16, :, 3] = 200, 255
    Image.fromarray(rgba).save(tmp_path / "rgba.png")
    g = load_goal_image(tmp_path / "rgba.png", 32)
    assert (g[:16, :, 0] == 200).all() and (g[16:] == 0).all()
    # non-square: centre crop (with a warning), not squashed
    wide = np.zeros((120, 400, 3), np.uint8)
    wide[:, 140:260] = 255  # the centre 120 x 120 square is white, the sides black
    Image.fromarray(wide).save(tmp_path / "wide.png")
    with caplog.at_level("WARNING"):
        g = load_goal_image(tmp_path / "wide.png", 32)
    assert (g > 250).all() and "400x120 px, not square" in caplog.text
    # degenerate sizes and a decompression bomb: clear errors
    for shape in [(0, 0, 3), (1, 1000, 3)]:
        with pytest.raises(ValueError, match="too small to be a goal image"):
            load_goal_image(np.zeros(shape, np.uint8), 32)
    bomb = _png_header_only(tmp_path / "bomb.png", 20000, 10000)  # 200 Mpx
    with pytest.raises(ValueError, match=r"too large to load safely .*Downscale it"):
        load_goal_image(bomb, 32)
    # the env uses it: a 16-bit goal file arrives as the 8-bit goal observation
    env = GoalImageAdroitEnv(task="door", image_size=32, episode_length=2, goal_image=gray16)
    obs, _ = env.reset(seed=0)
    assert np.abs(obs["pixels"]["goal"].astype(int) - 129).max() <= 1
    env.close()


# ------------------------------------------------------------------------------------------------ 9. smaller
class Code:  # a pickled object: unpickling it would need this code
    pass


@pytest.mark.parametrize("cli", ["lerobot-gcvrl-train", "lerobot-train"])
def test_9_train_clis_show_why_the_env_config_is_invalid(cli, tmp_path):
    cmd = [sys.executable, "-m", "lerobot_gcvrl.scripts.train"] if cli == "lerobot-gcvrl-train" else \
        [BIN / "lerobot-train"]
    res = run([*cmd, "--env.type=gcvrl_adroit", "--env.task=drawer", "--policy.type=gcvrl_tdmpc",
               "--dataset.repo_id=local/x", f"--output_dir={tmp_path / 'out'}"])
    one_clear_error(res, "Unknown gcvrl_adroit task 'drawer'; choose one of ['door', 'hammer', 'pen']")
    assert not (tmp_path / "out").exists()


def test_9_vip_errors_name_the_file_and_a_real_flag(tmp_path, monkeypatch):
    import torch

    from lerobot_gcvrl.errors import VIPWeightsUnavailableError
    from lerobot_gcvrl.rewards.vip_model import (
        VIPEncoder,
        VIPEncoderConfig,
        load_vip_encoder,
        save_vip_encoder,
    )

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(VIPWeightsUnavailableError) as err:
        load_vip_encoder("official")
    assert "--online.vip_path=" in str(err.value) and "--vip_weights" not in str(err.value)

    torch.save({"vip": Code()}, tmp_path / "code.pt")
    with pytest.raises(ValueError) as err:
        load_vip_encoder(tmp_path / "code.pt")
    assert "needs to run code" in str(err.value) and "weights_only=False" not in str(err.value)

    folder = save_vip_encoder(VIPEncoder(VIPEncoderConfig(size=18, hidden_dim=8, input_size=32)), tmp_path / "vip")
    (folder / "model.safetensors").write_bytes(os.urandom(4096))
    with pytest.raises(ValueError, match=r"model\.safetensors is not a readable safetensors file"):
        load_vip_encoder(folder)


def test_9_eval_names_a_damaged_model_file(finished_run, tmp_path):
    ckpt = tmp_path / "pretrained_model"
    shutil.copytree(finished_run / "checkpoints" / "last" / "pretrained_model", ckpt)
    (ckpt / "model.safetensors").write_bytes(os.urandom(5000))
    out = tmp_path / "eval"
    res = run([sys.executable, "-m", "lerobot_gcvrl.scripts.eval", f"--policy.path={ckpt}", "--env.task=door",
               f"--env.image_size={IMAGE_SIZE}", f"--env.episode_length={EPISODE_LENGTH}", "--episodes=1",
               f"--output_dir={out}"])
    err = one_clear_error(res, f"{ckpt / 'model.safetensors'}: not a readable safetensors file")
    assert "Traceback" not in err and not out.exists()

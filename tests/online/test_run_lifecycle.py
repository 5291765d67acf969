"""One run per output dir (a lock), resuming a copied run, SIGTERM: through the real lerobot-gcvrl-train on a tiny
DMControl run (no dataset needed)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lerobot_gcvrl.errors import RunLockedError
from lerobot_gcvrl.online.run_lock import LOCK_NAME, RunLock

pytest.importorskip("dm_control", reason="dm-control is the optional `dmc` extra (make setup installs it)")

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--config_path=configs/dmc/cartpole-swingup.json", "--policy.mlp_dim=32", "--policy.enc_dim=16",
        "--policy.latent_dim=8", "--policy.num_samples=16", "--policy.num_elites=4", "--policy.num_pi_trajs=2",
        "--policy.iterations=2", "--batch_size=16", "--online.seed_steps=125", "--online.eval_freq=10000",
        "--online.eval_episodes=1", "--online.eval_videos=0", "--online.save_freq=125"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}


def train(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "lerobot_gcvrl.scripts.train", *args], capture_output=True,
                          text=True, timeout=timeout, env=ENV, cwd=ROOT)


def test_lock_refuses_a_live_owner_and_takes_over_a_stale_one(tmp_path):
    out = tmp_path / "run"
    with RunLock(out):
        assert json.loads((out / LOCK_NAME).read_text())["pid"] == os.getpid()
        with pytest.raises(RunLockedError, match="in use by another run"):
            RunLock(out).acquire()
    assert not out.exists()  # created by the lock, empty after: removed
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    out.mkdir()
    (out / LOCK_NAME).write_text(json.dumps({"pid": int(gone.stdout), "host": socket.gethostname()}))
    with RunLock(out) as lock:  # stale: taken over
        assert lock.held
    assert out.is_dir() and not (out / LOCK_NAME).exists()  # the folder was there before: kept
    (out / LOCK_NAME).write_text(json.dumps({"pid": 1, "host": "another-host"}))
    with pytest.raises(RunLockedError, match="run on host another-host"):
        RunLock(out).acquire()


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_second_run_refused_sigterm_checkpoints_and_resume_continues(tmp_path):
    out = tmp_path / "run"
    first = subprocess.Popen([sys.executable, "-m", "lerobot_gcvrl.scripts.train", *TINY, f"--output_dir={out}",
                              "--online.agent_steps=5000"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env=ENV, cwd=ROOT)
    deadline = time.time() + 300
    while not (out / "train_log.csv").exists() and time.time() < deadline:
        time.sleep(1)
    assert (out / "train_log.csv").exists(), first.communicate()[1][-3000:] if first.poll() is not None else "slow"
    while not (out / "checkpoints/last/pretrained_model/train_config.json").exists() and time.time() < deadline:
        time.sleep(1)
    # a fresh start there is refused (the folder holds checkpoints), a resume of it by the lock
    fresh = train(*TINY, f"--output_dir={out}", "--online.agent_steps=5000")
    assert fresh.returncode == 1 and "holds a run with checkpoints" in fresh.stderr
    second = train(f"--config_path={out}/checkpoints/last/pretrained_model/train_config.json", "--resume=true")
    assert second.returncode == 1 and "in use by another run" in second.stderr and "Traceback" not in second.stderr
    first.send_signal(signal.SIGTERM)
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 143, stderr[-3000:]
    assert "stopped by SIGTERM at agent step" in stdout and "--resume=true" in stdout
    state = json.loads((out / "checkpoints/last/training_state/online_state.json").read_text())
    assert state["step"] >= 125 and not (out / LOCK_NAME).exists()
    resumed = train(f"--config_path={out}/checkpoints/last/pretrained_model/train_config.json", "--resume=true",
                    f"--online.agent_steps={state['step'] + 125}")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert json.loads((out / "summary.json").read_text())["agent_steps"] == state["step"] + 125


def test_resuming_a_copied_run_continues_the_copy(tmp_path):
    original, copy = tmp_path / "original", tmp_path / "copy"
    res = train(*TINY, f"--output_dir={original}", "--online.agent_steps=125")
    assert res.returncode == 0, res.stderr[-3000:]
    shutil.copytree(original, copy, symlinks=True)
    before = sorted(p.name for p in (original / "checkpoints").iterdir())
    res = train(f"--config_path={copy}/checkpoints/last/pretrained_model/train_config.json", "--resume=true",
                "--online.agent_steps=250")
    assert res.returncode == 0, res.stderr[-3000:]
    assert f"resuming the run in {copy}" in res.stdout
    assert sorted(p.name for p in (original / "checkpoints").iterdir()) == before  # the original is untouched
    assert (copy / "checkpoints" / "000250").is_dir()
    res = train(f"--config_path={copy}/checkpoints/last/pretrained_model/train_config.json", "--resume=true",
                "--online.agent_steps=375", f"--output_dir={original}")
    assert res.returncode == 1 and "a run resumes in its own folder" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_resume_without_a_checkpoint_names_the_run_folder_and_the_fix(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "train_log.csv").write_text("step\n")  # a start killed before its first checkpoint
    res = train(*TINY, f"--output_dir={out}", "--resume=true")
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert f"{out} has no checkpoint" in res.stderr and "without --resume=true to start over" in res.stderr
    res = train(*TINY, f"--output_dir={out}", "--online.agent_steps=125")  # the same command, fresh: starts over
    assert res.returncode == 0, res.stderr[-3000:]
    assert "has no checkpoint (a start killed before its first one): 1 of its entries moved to" in res.stdout

"""Issue 36 (second round), items 8 and 10: a non-UTF-8 run folder refused up front (a renamed one resumes), and
one-line errors from every console script (lerobot_gcvrl/cli.py) and from LeRobot's `lerobot-train` / `lerobot-eval`
for our errors. Items 1 and 7: tests/test_dataset_checks.py; item 11: tests/scripts/test_eval_defaults.py.

Each test runs the real CLI (or API) on a bad input made in a temp dir and asserts the message and that nothing was
written or lost. Real MuJoCo, real LeRobotDatasets with mp4 videos, tiny sizes.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

from tests.online.conftest import EPISODE_LENGTH, IMAGE_SIZE
from tests.online.test_train_loop import TINY_POLICY
from tests.test_errors import (
    BIN,
    ENV,
    REPO,
    gcvrl_train,
    resume_args,
    run,
    snapshot,
    train_args,
)

DOOR_POLICY = REPO / "policies" / "door_d_balanced"


def error_line(res: subprocess.CompletedProcess, prog: str, *needles: str) -> str:
    """Exit code 1, no traceback, and exactly one `<prog>: error: ...` line holding every needle."""
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-3000:]
    assert "Traceback" not in res.stderr, res.stderr[-4000:]
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith(f"{prog}: error: ")]
    assert len(lines) == 1, res.stderr[-3000:]
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in:\n{lines[0]}"
    return lines[0]


def lerobot_train(dataset, out, *extra) -> subprocess.CompletedProcess:
    return run([BIN / "lerobot-train", *TINY_POLICY, "--dataset.repo_id=local/x", f"--dataset.root={dataset}",
                "--env.type=gcvrl_adroit", "--env.task=door", f"--env.image_size={IMAGE_SIZE}", "--steps=2",
                "--batch_size=2", "--num_workers=0", f"--output_dir={out}", *extra])


# ------------------------------------------------------------------------------------------------ 8. non-UTF-8
def resume_in(out: Path) -> list[str]:
    """Resume the run in `out` without --output_dir (a run resumes in the folder its checkpoint is in)."""
    return [a for a in resume_args(out, **{"online.agent_steps": 3 * EPISODE_LENGTH}) if
            not a.startswith("--output_dir")]


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_8_a_non_utf8_run_folder_is_refused_and_a_renamed_one_resumes(door_data, finished_run, tmp_path):
    bad = Path(os.fsdecode(str(tmp_path).encode() + b"/run_\xff"))
    res = gcvrl_train(train_args(door_data, bad, agent_steps=EPISODE_LENGTH))
    error_line(res, "lerobot-gcvrl-train", "run_\\xff is not valid UTF-8", "Give --output_dir a UTF-8 name")
    assert not bad.exists()
    shutil.copytree(finished_run, bad, symlinks=True)  # a run made there (by an older version)
    before = snapshot(bad)
    res = gcvrl_train(resume_in(bad))
    error_line(res, "lerobot-gcvrl-train", "is not valid UTF-8", "Rename the run folder (mv) to a UTF-8 name")
    assert snapshot(bad) == before  # not called damaged, nothing touched
    good = bad.rename(tmp_path / "run_ok")
    res = gcvrl_train(resume_in(good))
    assert res.returncode == 0, res.stderr[-4000:]
    assert (good / "checkpoints" / "000018" / "pretrained_model" / "model.safetensors").is_file()


# ------------------------------------------------------------------------------------------------ 10. one line
def test_10_every_console_script_runs_through_the_common_wrapper():
    import importlib

    from lerobot_gcvrl import cli

    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(scripts) == set(cli.SCRIPTS)
    for prog, target in scripts.items():
        assert target == f"lerobot_gcvrl.cli:{prog.replace('-', '_')}" and callable(getattr(cli, target.split(':')[1]))
        module, function = cli.SCRIPTS[prog].split(":")
        assert callable(getattr(importlib.import_module(module), function))


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_10_goal_image_errors_are_one_line(door_data, tmp_path):
    folder = tmp_path / "goals"
    folder.mkdir()
    res = run([BIN / "lerobot-gcvrl-eval", f"--policy.path={DOOR_POLICY}", "--env.task=door",
               f"--env.goal_image={folder}", f"--output_dir={tmp_path / 'eval'}"])
    error_line(res, "lerobot-gcvrl-eval", f"{folder} is a directory, expected an image file")
    (bad := tmp_path / "goal.png").write_bytes(b"not a png")
    out = tmp_path / "run"
    res = gcvrl_train(train_args(door_data, out, agent_steps=EPISODE_LENGTH) + [f"--env.goal_image={bad}"])
    error_line(res, "lerobot-gcvrl-train", f"Goal image {bad} is not a readable image file")
    assert not out.exists() and not (tmp_path / "eval").exists()


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_10_vip_weights_errors_are_one_line(door_data, tmp_path):
    out = tmp_path / "run"
    args = train_args(door_data, out, agent_steps=EPISODE_LENGTH)
    vip = dict(use_vip_reward="true", use_sparse_reward="true")
    res = gcvrl_train(args + [f"--online.{k}={v}" for k, v in vip.items()] + ["--online.vip_path=outputs/vip/nope"])
    error_line(res, "lerobot-gcvrl-train", "online.vip_path=outputs/vip/nope does not exist",
               f"lerobot-gcvrl-train-vip --dataset {door_data} --output-dir outputs/vip/nope")
    assert not out.exists()
    res = gcvrl_train(args + [f"--online.{k}={v}" for k, v in vip.items()] + ["--online.vip_path=official"])
    error_line(res, "lerobot-gcvrl-train", "Offline mode is on", "--online.vip_path=")
    assert not (out / "checkpoints").exists()


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_10_malformed_json_names_the_file(tmp_path):
    config = tmp_path / "d_balanced.json"
    config.write_text((REPO / "configs" / "door" / "d_balanced.json").read_text()[:300])
    res = run([BIN / "lerobot-gcvrl-train", f"--config_path={config}", f"--output_dir={tmp_path / 'run'}"])
    error_line(res, "lerobot-gcvrl-train", f"{config} is not valid JSON")
    policy = tmp_path / "policy"
    shutil.copytree(DOOR_POLICY, policy)
    (policy / "config.json").write_text((DOOR_POLICY / "config.json").read_text()[:100])
    res = run([BIN / "lerobot-gcvrl-eval", f"--policy.path={policy}", f"--output_dir={tmp_path / 'eval'}"])
    error_line(res, "lerobot-gcvrl-eval", f"{policy / 'config.json'} is not valid JSON")
    assert not (tmp_path / "run").exists() and not (tmp_path / "eval").exists()


def _in_mount_namespace(mount: str, cmd: list) -> subprocess.CompletedProcess:
    """cmd with a real read-only folder or a real full disk: a private mount namespace (root in a container)."""
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1)")
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("cannot make a mount namespace here (needs root / CAP_SYS_ADMIN)")
    line = " ".join(f"'{c}'" for c in map(str, cmd))
    return subprocess.run(["unshare", "-m", "sh", "-c", f"{mount} && exec {line}"], capture_output=True, text=True,
                          timeout=400, env=ENV)


def test_10_disk_full_is_one_line_naming_the_path(tmp_path):
    out = tmp_path / "full"
    out.mkdir()
    res = _in_mount_namespace(f"mount -t tmpfs -o size=256k tmpfs {out}", [
        BIN / "lerobot-gcvrl-train-vip", "--synthetic-door", "1", "--env-image-size", "32", "--episode-length", "8",
        "--image-size", "32", "--hidden-dim", "16", "--steps", "1", "--batch-size", "2", "--num-threads", "1",
        "--output-dir", out / "vip"])
    error_line(res, "lerobot-gcvrl-train-vip", "no space left on the device writing", str(out / "vip"))
    assert list(out.iterdir()) == []  # the tmpfs went with the namespace; nothing landed beneath it


@pytest.mark.parametrize("cli", ["lerobot-gcvrl-train", "lerobot-gcvrl-sweep"])
def test_10_read_only_output_dir_or_sweep_root_is_one_line(door_data, tmp_path, cli):
    ro = tmp_path / "ro"
    ro.mkdir()
    if cli == "lerobot-gcvrl-train":
        cmd = [BIN / cli, *train_args(door_data, ro / "run", agent_steps=EPISODE_LENGTH)]
    else:
        cmd = [BIN / cli, "run", "--root", ro / "sweep", "--tasks", "door", "--configs", "oracle_d", "--seeds", "1",
               "--results", "none"]
    res = _in_mount_namespace(f"mount --bind -o ro {ro} {ro}", cmd)
    error_line(res, cli, f"cannot write {ro}", "Read-only file system", "Give a writable folder")
    assert list(ro.iterdir()) == []


class Code:  # a pickled object: unpickling it would need this code
    pass


def test_10_import_demos_errors_are_one_line(tmp_path):
    import torch

    source = tmp_path / "demos"
    source.mkdir()
    torch.save({"actions": Code(), "infos": []}, source / "door_0.pt")
    out = tmp_path / "dataset"
    res = run([BIN / "lerobot-gcvrl-import-demos", "--format", "modem", "--task", "door", "--source", source,
               "--root", out])
    error_line(res, "lerobot-gcvrl-import-demos", str(source / "door_0.pt"))
    assert not out.exists()


def test_10_checkpoint_folder_without_pretrained_model_is_one_line(finished_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(finished_run, run_dir, symlinks=True)
    step = run_dir / "checkpoints" / "000006"
    shutil.rmtree(step / "pretrained_model")
    before = snapshot(run_dir)
    res = run([BIN / "lerobot-gcvrl-eval", f"--policy.path={step}", f"--output_dir={tmp_path / 'eval'}"])
    error_line(res, "lerobot-gcvrl-eval", f"{step} is a checkpoint folder without pretrained_model/config.json")
    res = run([BIN / "lerobot-gcvrl-train", f"--config_path={step}/pretrained_model/train_config.json",
               "--resume=true"])
    error_line(res, "lerobot-gcvrl-train", f"{step}/pretrained_model/train_config.json does not exist")
    assert snapshot(run_dir) == before and not (tmp_path / "eval").exists()


def test_10_gcvrl_debug_shows_the_full_traceback(tmp_path):
    res = subprocess.run([str(BIN / "lerobot-gcvrl-eval"), f"--policy.path={tmp_path / 'nope'}"], capture_output=True,
                         text=True, timeout=200, env={**ENV, "GCVRL_DEBUG": "1"})
    assert res.returncode == 1 and "Traceback" in res.stderr and "does not exist" in res.stderr

"""A BC-only run (`--online.agent_steps=0`): phase 1, the BC policy's eval, its checkpoint; and a budget shorter
than one episode still runs (the buffer holds at least one episode)."""

from __future__ import annotations

import csv
import json

from tests.online.conftest import EPISODE_LENGTH
from tests.online.test_train_loop import cli_args, run_cli


def test_bc_only_run_trains_evaluates_and_saves_the_bc_policy(tiny_door_dataset, tiny_vip, tmp_path):
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    out = tmp_path / "bc"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=0, bc_steps=3))
    assert res.returncode == 0, res.stderr[-4000:]
    assert "BC-only policy success" in res.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agent_steps"] == 0 and summary["updates"] == 0 and summary["buffer_frames"] == 0
    assert summary["final_eval_success"] == summary["bc_success"] is not None
    evals = list(csv.DictReader(open(out / "eval_log.csv")))
    assert [(r["step"], r["phase"]) for r in evals] == [("0", "bc")]
    model = out / "checkpoints" / "last" / "pretrained_model"
    policy = GCVRLTDMPCPolicy.from_pretrained(model)
    assert policy.config.type == "gcvrl_tdmpc"
    assert _adam_steps(out) == {3.0}  # one Adam for both phases: phase 2 would go on from BC's moments


def test_separate_bc_optimizer_starts_phase_2_from_a_fresh_adam_state(tiny_door_dataset, tiny_vip, tmp_path):
    out = tmp_path / "bc_separate"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=0, bc_steps=3, separate_bc_optimizer=True))
    assert res.returncode == 0, res.stderr[-4000:]
    assert _adam_steps(out) == set()  # MoDem's separate BC optimizer: nothing of BC's Adam state is left


def _adam_steps(out) -> set[float]:
    """The step counts of the Adam state saved in the run's last checkpoint, over its parameters."""
    from lerobot.optim.optimizers import load_optimizer_state_dict

    state = load_optimizer_state_dict(out / "checkpoints" / "last" / "training_state")["state"]
    return {float(s["step"]) for s in state.values()}


def test_bc_only_needs_bc(tiny_door_dataset, tiny_vip, tmp_path):
    res = run_cli(cli_args(tiny_door_dataset, tmp_path / "x", tiny_vip, agent_steps=0, bc_pretrain=False,
                           demo_schedule="none"))
    assert res.returncode != 0
    assert "0 for a BC-only run" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "x").exists()


def test_budget_shorter_than_an_episode_runs(tiny_door_dataset, tiny_vip, tmp_path):
    out = tmp_path / "short"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=EPISODE_LENGTH - 2, seed_steps=0,
                           eval_freq=EPISODE_LENGTH, save_freq=EPISODE_LENGTH))
    assert res.returncode == 0, res.stderr[-4000:]
    assert json.loads((out / "summary.json").read_text())["agent_steps"] == EPISODE_LENGTH

"""The whole loop (Algorithm 1) through the real CLI: tiny images, tiny model, few steps."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.figures import probe_command, probe_env
from tests.online.conftest import EPISODE_LENGTH, IMAGE_SIZE

TINY_POLICY = [
    "--policy.type=gcvrl_tdmpc", "--policy.device=cpu", "--policy.push_to_hub=false",
    "--policy.latent_dim=8", "--policy.mlp_dim=32", "--policy.enc_dim=32", "--policy.num_channels=8",
    "--policy.num_samples=16", "--policy.num_elites=4", "--policy.num_pi_trajs=4", "--policy.iterations=2",
    "--policy.horizon=2", "--policy.drop_n_last_frames=1",
]


def cli_args(dataset, out, vip, **online):
    args = [
        f"--dataset.repo_id=local/tiny_door", f"--dataset.root={dataset}",
        "--env.type=gcvrl_adroit", "--env.task=door", f"--env.image_size={IMAGE_SIZE}",
        f"--env.episode_length={EPISODE_LENGTH}", f"--output_dir={out}", "--batch_size=4", "--seed=1",
        *TINY_POLICY,
        f"--online.vip_path={vip}",
    ]
    defaults = dict(agent_steps=4 * EPISODE_LENGTH, seed_steps=EPISODE_LENGTH, bc_steps=3, eval_freq=2 * EPISODE_LENGTH,
                    eval_episodes=1, eval_videos=1, save_freq=EPISODE_LENGTH, demo_schedule="linear",
                    demo_share_steps=20)
    defaults.update(online)
    args += [f"--online.{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in defaults.items()]
    return args


def run_cli(args, timeout=600, figures=None):
    """lerobot_gcvrl.scripts.train in a subprocess; with `figures` (a JSON path), what its figures draw is recorded
    there (tests/figures.py)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    cmd = [sys.executable, "-m", "lerobot_gcvrl.scripts.train", *args]
    if figures is not None:
        cmd, env = probe_command(figures, "lerobot_gcvrl.scripts.train", *args), probe_env(env)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


def test_end_to_end_run_through_the_cli(tiny_door_dataset, tiny_vip, tmp_path):
    out = tmp_path / "run"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip), figures=tmp_path / "figures.json")
    assert res.returncode == 0, res.stderr[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agent_steps"] == 4 * EPISODE_LENGTH and summary["buffer_frames"] == 4 * EPISODE_LENGTH
    assert summary["updates"] == 4 * EPISODE_LENGTH  # seed_steps at once, then one per agent step
    assert set(summary["time_split_s"]) >= {"env", "act", "vip", "update", "bc", "eval"}
    assert summary["machine"]["cpu"] and summary["machine"]["bf16"] is False  # where it ran (this run is fp32)
    evals = list(csv.DictReader(open(out / "eval_log.csv")))
    assert [int(r["step"]) for r in evals] == [0, 12, 24]
    assert [r["phase"] for r in evals] == ["bc", "step", "step"]
    # bc_success is the BC-only policy's eval (step 0); the last eval is the summary's final success
    assert summary["bc_success"] == float(evals[0]["success_rate"])
    assert summary["final_eval_success"] == float(evals[-1]["success_rate"])
    assert all(r["avg_dense_return"] not in ("", "nan") for r in evals)  # analysis-only progress measure
    assert (out / "learning_curve.png").is_file()
    # The learning curve after the last eval: the eval log's success (%) against agent steps and wall clock, its
    # dense return against steps, and the BC-only policy's success as a reference line.
    figure = json.loads((tmp_path / "figures.json").read_text())["learning_curve.png"]
    by_steps, by_time, dense = figure["axes"]
    assert figure["suptitle"].startswith("door: ")
    assert (by_steps["xlabel"], by_time["xlabel"], by_steps["ylabel"]) == ("agent steps", "wall clock (min)",
                                                                           "eval success (%)")
    success = [100 * float(r["success_rate"]) for r in evals]
    bc_line = [100 * summary["bc_success"]] * 2
    for ax, x in ((by_steps, [0, 12, 24]), (by_time, [float(r["wall_s"]) / 60 for r in evals])):
        run_line, reference = ax["lines"]
        assert run_line["x"] == pytest.approx(x) and run_line["y"] == pytest.approx(success)
        assert reference["label"] == "BC-only policy" and reference["y"] == pytest.approx(bc_line)
    assert by_steps["legend"] == [by_steps["lines"][0]["label"], "BC-only policy"]
    ((dense_line,),) = [dense["lines"]]
    assert dense_line["x"] == [0, 12, 24]
    assert dense_line["y"] == pytest.approx([float(r["avg_dense_return"]) for r in evals])
    assert dense["ylabel"] == "simulator dense return (analysis only)"
    (video,) = (out / "eval" / "step_000024" / "videos").glob("eval_episode_0_*.mp4")  # _success / _fail
    assert video.stat().st_size > 0
    import av

    with av.open(str(video)) as container:  # >= 224 px whatever the policy's 32 px view: policy view | goal
        stream = container.streams.video[0]
        assert (stream.height, stream.width) == (224, 448)
    last = out / "checkpoints" / "last"
    assert (last / "pretrained_model" / "model.safetensors").is_file()
    assert (last / "training_state" / "online_buffer.npz").is_file()
    train_rows = list(csv.DictReader(open(out / "train_log.csv")))
    assert [float(r["demo_share"]) for r in train_rows] == pytest.approx([0.75 - 0.5 * min(s / 20, 1)
                                                                          for s in (6, 12, 18, 24)])


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_checkpoint_loads_in_lerobot_eval(tiny_door_dataset, tiny_vip, tmp_path):
    """The checkpoint's pretrained_model/ is a LeRobot policy: lerobot-eval rolls it out in our env."""
    out = tmp_path / "run"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=EPISODE_LENGTH, seed_steps=0,
                           use_vip_reward=False, bc_pretrain=False, demo_schedule="none"))
    assert res.returncode == 0, res.stderr[-4000:]
    # without seeding the first episode is trained on too (once fell through with 0 updates)
    assert json.loads((out / "summary.json").read_text())["updates"] == EPISODE_LENGTH
    eval_out = tmp_path / "eval"
    bin_dir = Path(sys.executable).parent
    r = subprocess.run([str(bin_dir / "lerobot-eval"), f"--policy.path={out}/checkpoints/last/pretrained_model",
                        "--env.type=gcvrl_adroit", "--env.task=door", f"--env.image_size={IMAGE_SIZE}",
                        f"--env.episode_length={EPISODE_LENGTH}", "--eval.n_episodes=1", "--eval.batch_size=1",
                        f"--output_dir={eval_out}"], capture_output=True, text=True, timeout=600,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-4000:]
    overall = json.loads((eval_out / "eval_info.json").read_text())["overall"]
    # one episode of EPISODE_LENGTH steps in our env: the tiny policy never opens the door, so every step's sparse
    # reward is -1
    assert overall["n_episodes"] == 1 and overall["pc_success"] == 0.0
    assert overall["avg_sum_reward"] == pytest.approx(-EPISODE_LENGTH)


@pytest.mark.parametrize("flags,expect", [
    (dict(use_vip_reward=True, use_sparse_reward=True), "both"),
    (dict(use_vip_reward=False, use_sparse_reward=True), "sparse"),
    (dict(use_vip_reward=True, use_sparse_reward=False), "vip"),
    (dict(use_vip_reward=False, use_sparse_reward=False, oracle_dense_reward=True, bc_pretrain=False,
          demo_schedule="none"), "dense"),
    # the ceiling diagnostic with (d)'s other settings: demos (labelled by replaying their sim states) + sparse
    (dict(use_vip_reward=False, use_sparse_reward=True, oracle_dense_reward=True), "dense"),
])
def test_reward_flags_change_what_is_stored(tiny_door_dataset, tiny_vip, tmp_path, flags, expect):
    from lerobot_gcvrl.online.buffer import SequenceBuffer

    out = tmp_path / "run"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=EPISODE_LENGTH, seed_steps=0, bc_steps=1,
                           eval_freq=100, **flags))
    assert res.returncode == 0, res.stderr[-4000:]
    buf = SequenceBuffer.load(out / "checkpoints" / "last" / "training_state" / "online_buffer.npz")
    n = len(buf)
    r, vip, sparse = buf.rewards[:n], buf.vip_rewards[:n], buf.sparse_rewards[:n]
    assert np.all(sparse == -1.0)  # random-ish tiny policy never opens the door
    if flags["use_vip_reward"]:
        assert np.all(vip < 0) and np.ptp(vip) > 0  # VIP values V(s_t+1; g) < 0 and differ from frame to frame
    else:
        assert np.all(vip == 0)  # no VIP model is even loaded
    if expect == "dense":  # the diagnostic trains on the simulator's dense reward: negative, varying, not sparse
        assert np.ptp(r) > 0 and not np.allclose(r, sparse)
        return
    expected = {"both": vip + sparse, "sparse": sparse, "vip": vip}[expect]
    np.testing.assert_allclose(r, expected, rtol=1e-6)


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_resume_after_kill_continues_with_the_buffer(tiny_door_dataset, tiny_vip, tmp_path):
    out = tmp_path / "run"
    total = 30 * EPISODE_LENGTH
    args = cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=total, seed_steps=0, bc_steps=1, eval_freq=10_000,
                    save_freq=EPISODE_LENGTH)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "lerobot_gcvrl.scripts.train", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    ckpts = out / "checkpoints"
    deadline = time.time() + 400
    try:
        while time.time() < deadline:
            done = [p for p in ckpts.glob("[0-9]*") if p.is_dir()] if ckpts.exists() else []
            if len(done) >= 2:
                break
            assert proc.poll() is None, "training ended before it could be killed"
            time.sleep(0.2)
        proc.send_signal(signal.SIGKILL)  # kill -9, mid-run
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    last = (ckpts / "last").resolve()
    state = json.loads((last / "training_state" / "online_state.json").read_text())
    killed_at = state["step"]
    assert 0 < killed_at < total
    from lerobot_gcvrl.online.buffer import SequenceBuffer

    assert len(SequenceBuffer.load(last / "training_state" / "online_buffer.npz")) == killed_at

    # Resume for two more episodes; the buffer continues from the checkpoint's size and step.
    resume_total = killed_at + 2 * EPISODE_LENGTH
    res = run_cli([f"--config_path={last}/pretrained_model/train_config.json", "--resume=true",
                   f"--online.agent_steps={resume_total}"])
    assert res.returncode == 0, res.stderr[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agent_steps"] == resume_total
    assert summary["buffer_frames"] == resume_total
    rows = list(csv.DictReader(open(out / "train_log.csv")))
    steps = [int(r["step"]) for r in rows]
    assert steps[-2:] == [killed_at + EPISODE_LENGTH, resume_total]


def test_wall_clock_checkpoints_come_on_time_and_change_nothing_learned(tiny_door_dataset, tiny_vip, tmp_path):
    """--online.save_every_min: a checkpoint at the first episode end after that many minutes (here: every episode)
    between the step milestones (here: every 2 episodes), each deleted once a newer one is complete so they do not
    pile up; the run logs what a run without them logs."""
    logs, ckpts, err = {}, {}, {}
    for name, extra in (("steps_only", {}), ("wall_clock", {"save_every_min": 1e-6})):
        out = tmp_path / name
        res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, save_freq=2 * EPISODE_LENGTH, eval_freq=10_000,
                               **extra))
        assert res.returncode == 0, res.stderr[-4000:]
        ckpts[name] = sorted(int(p.name) for p in (out / "checkpoints").glob("[0-9]*"))
        logs[name] = [{k: v for k, v in r.items() if k != "wall_s" and not k.startswith("s_")}
                      for r in csv.DictReader(open(out / "train_log.csv"))]
        err[name] = res.stdout + res.stderr
    for step in (EPISODE_LENGTH, 3 * EPISODE_LENGTH):  # the interim ones between the milestones
        assert f"checkpoint at agent step {step} (" in err["wall_clock"]
    assert "checkpoint at agent step" not in err["steps_only"]
    assert ckpts["wall_clock"] == ckpts["steps_only"] == [2 * EPISODE_LENGTH, 4 * EPISODE_LENGTH]
    assert logs["wall_clock"] == logs["steps_only"]


def test_a_resumed_run_keeps_the_checkpoint_cadence(tiny_door_dataset, tiny_vip, tmp_path):
    """A checkpoint stores next_save = its own step; resuming must move it on (it wrote an extra checkpoint at the
    first episode end after every resume): from 2 episodes to 5 with save_freq = 2 episodes, checkpoints at 4 and 5."""
    out = tmp_path / "run"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=2 * EPISODE_LENGTH, seed_steps=0, bc_steps=1,
                           eval_freq=10_000, save_freq=2 * EPISODE_LENGTH))
    assert res.returncode == 0, res.stderr[-4000:]
    last = (out / "checkpoints" / "last").resolve()
    res = run_cli([f"--config_path={last}/pretrained_model/train_config.json", "--resume=true",
                   f"--online.agent_steps={5 * EPISODE_LENGTH}"])
    assert res.returncode == 0, res.stderr[-4000:]
    steps = sorted(int(p.name) for p in (out / "checkpoints").glob("[0-9]*"))
    assert steps == [2 * EPISODE_LENGTH, 4 * EPISODE_LENGTH, 5 * EPISODE_LENGTH]


def test_gcvrl_eval_cli_writes_success_json_and_videos(tiny_door_dataset, tiny_vip, tmp_path):
    out = tmp_path / "run"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=EPISODE_LENGTH, seed_steps=0,
                           use_vip_reward=False, bc_pretrain=False, demo_schedule="none"))
    assert res.returncode == 0, res.stderr[-4000:]
    ev = tmp_path / "eval"
    common = ["--env.task=door", f"--env.episode_length={EPISODE_LENGTH}", "--episodes=2", "--videos=1",
              f"--output_dir={ev}"]
    r = subprocess.run([sys.executable, "-m", "lerobot_gcvrl.scripts.eval",
                        f"--policy.path={out}/checkpoints/last/pretrained_model", f"--env.image_size={IMAGE_SIZE}",
                        *common], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]
    info = json.loads((ev / "eval_info.json").read_text())
    eps = info["episodes"]
    assert info["n_episodes"] == 2 and len(eps) == 2 and eps[1]["seed"] == eps[0]["seed"] + 1
    # the summary is the episodes' mean, each episode ran its full length with the sparse reward (success - 1 a step)
    assert info["success_rate"] == pytest.approx(np.mean([e["success"] for e in eps]))
    assert info["avg_return"] == pytest.approx(np.mean([e["return"] for e in eps]))
    assert all(e["length"] == EPISODE_LENGTH and -EPISODE_LENGTH <= e["return"] <= 0 for e in eps)
    assert all(e["success"] == (e["first_success_step"] is not None) for e in eps)
    assert all(-0.1 < e["final_door_hinge"] < 1.8 and np.isfinite(e["dense_return"]) for e in info["episodes"])
    assert next((ev / "videos").glob("eval_episode_0_*.mp4")).stat().st_size > 0
    assert not list((ev / "videos").glob("eval_episode_1*.mp4"))
    # A mismatched env (another image size) is one clear error.
    r = subprocess.run([sys.executable, "-m", "lerobot_gcvrl.scripts.eval",
                        f"--policy.path={out}/checkpoints/last/pretrained_model", "--env.image_size=48",
                        *common[:-1], f"--output_dir={tmp_path / 'eval2'}"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode != 0 and "image_size" in r.stderr


def test_train_log_columns_stay_aligned(tiny_door_dataset, tiny_vip, tmp_path):
    out = tmp_path / "run"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=3 * EPISODE_LENGTH,
                           seed_steps=EPISODE_LENGTH, eval_freq=100))
    assert res.returncode == 0, res.stderr[-4000:]
    rows = list(csv.DictReader(open(out / "train_log.csv")))
    assert [r["phase"] for r in rows] == ["seed", "tdmpc", "tdmpc"]
    assert all(None not in r for r in rows)  # no value without a column
    assert float(rows[-1]["loss_consistency"]) >= 0 and float(rows[-1]["s_update"]) > 0


def test_wandb_offline_logging(tiny_door_dataset, tiny_vip, tmp_path):
    out = tmp_path / "run"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=EPISODE_LENGTH, seed_steps=0,
                           use_vip_reward=False, bc_pretrain=False, demo_schedule="none", eval_freq=EPISODE_LENGTH)
                  + ["--wandb.enable=true", "--wandb.mode=offline", "--wandb.disable_artifact=true"])
    assert res.returncode == 0, res.stderr[-4000:]
    runs = list((out / "wandb").glob("offline-run-*"))
    assert runs and any(p.suffix == ".wandb" for p in runs[0].iterdir())


def test_logs_of_an_older_version_get_the_new_columns_on_resume(tmp_path):
    """A run resumed with a newer version keeps one consistent CSV: the old rows are rewritten under the new header."""
    from lerobot_gcvrl.online.csv_log import EVAL_FIELDS, append_csv, migrate_csv

    path = tmp_path / "eval_log.csv"
    path.write_text("step,wall_s,phase,success_rate,avg_return,n_episodes\n0,1.0,bc,0.0,-100.0,10\n")
    migrate_csv(path, EVAL_FIELDS)  # what a resume does before appending
    append_csv(path, {"step": 5, "wall_s": 2, "phase": "step", "success_rate": 0.1, "avg_return": -90,
                      "avg_dense_return": 3.5, "n_episodes": 10}, EVAL_FIELDS)
    rows = list(csv.DictReader(open(path)))
    assert list(rows[0]) == EVAL_FIELDS and [r["n_episodes"] for r in rows] == ["10", "10"]
    assert [r["avg_dense_return"] for r in rows] == ["", "3.5"]


def test_a_bc_phase_policy_config_still_trains_tdmpc_windows(tiny_door_dataset, tiny_vip, tmp_path):
    """--policy.phase=bc (as a lerobot-train BC config has) asks for BC's short windows; the online buffer must
    still give the tdmpc phase its frame_stack + H windows."""
    out = tmp_path / "run"
    res = run_cli([*cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=2 * EPISODE_LENGTH), "--policy.phase=bc"])
    assert res.returncode == 0, res.stderr[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agent_steps"] == 2 * EPISODE_LENGTH and summary["updates"] == 2 * EPISODE_LENGTH


def test_prioritized_replay_run_keeps_its_priorities_across_a_resume(tiny_door_dataset, tiny_vip, tmp_path):
    """--online.prioritized_replay=true (MoDem's PER): TD errors reach both buffers' priorities, the checkpoint
    holds them (online buffer file; the demo buffer's in online_state.json, as it is rebuilt from the dataset), and a
    resumed run starts from exactly those."""
    out = tmp_path / "run"
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=3 * EPISODE_LENGTH, prioritized_replay=True,
                           save_freq=3 * EPISODE_LENGTH))
    assert res.returncode == 0, res.stderr[-4000:]
    state_file = out / "checkpoints" / "last" / "training_state" / "online_state.json"
    state = json.loads(state_file.read_text())
    demo_p = np.asarray(state["demo_priorities"])
    assert demo_p.shape == (2 * EPISODE_LENGTH,)  # the tiny dataset's 2 episodes
    assert len(set(demo_p.round(6))) > 3 and "demo_max_priority" not in state
    with np.load(out / "checkpoints" / "last" / "training_state" / "online_buffer.npz") as z:
        online_p = z["priorities"]
    assert online_p.shape == (3 * EPISODE_LENGTH,) and len(set(online_p.round(6))) > 3  # TD errors, not all equal

    from lerobot_gcvrl.online.loop_state import LoopState

    assert LoopState.from_dict(state).demo_priorities == state["demo_priorities"]
    res = run_cli([f"--config_path={out}/checkpoints/last/pretrained_model/train_config.json", "--resume=true",
                   f"--online.agent_steps={4 * EPISODE_LENGTH}"])
    assert res.returncode == 0, res.stderr[-4000:]
    resumed = json.loads(state_file.read_text())
    assert resumed["step"] == 4 * EPISODE_LENGTH and resumed["demo_priorities"] != state["demo_priorities"]


def _parsed_config(args, monkeypatch):
    """The GCVRLTrainConfig lerobot-gcvrl-train would build from these flags (LeRobot's parser reads sys.argv)."""
    from lerobot.configs import parser as lerobot_parser

    from lerobot_gcvrl.online.configuration import GCVRLTrainConfig

    monkeypatch.setattr(sys, "argv", ["lerobot-gcvrl-train", *args])

    def parsed(cfg):
        return cfg

    parsed.__annotations__ = {"cfg": GCVRLTrainConfig}  # the parser reads the type (this module's are strings)
    return lerobot_parser.wrap()(parsed)()


@pytest.mark.slow  # two CLI runs and one in-process: `make test-all`
def test_sigterm_inside_the_seeding_block_checkpoints_and_the_resume_finishes_it(tiny_door_dataset, tiny_vip,
                                                                                tmp_path, monkeypatch):
    """The seed_steps updates at once (an hour on a CPU at TD-MPC's settings) stop on SIGTERM after the current
    update with a checkpoint that holds the updates still owed and that episode's log fields; the resumed run does
    the rest of the block, logs the episode once, and ends with the logs of a run never stopped."""
    from lerobot_gcvrl.online.loop import run_algorithm
    from lerobot_gcvrl.online.run import check_inputs, make_run
    from lerobot_gcvrl.online.termination import TerminationRequest

    seed_steps, stop_after = 2 * EPISODE_LENGTH, 5
    flags = dict(agent_steps=3 * EPISODE_LENGTH, seed_steps=seed_steps, eval_freq=10_000)
    logs = {}
    res = run_cli(cli_args(tiny_door_dataset, tmp_path / "whole", tiny_vip, **flags))
    assert res.returncode == 0, res.stderr[-4000:]

    cfg = _parsed_config(cli_args(tiny_door_dataset, tmp_path / "stopped", tiny_vip, **flags), monkeypatch)
    run, termination = make_run(cfg, check_inputs(cfg)), TerminationRequest()
    training_step, calls = run.trainer.training_step, []

    def counted_step():  # SIGTERM arrives during the block's 5th update (BC's steps, at step 0, do not count)
        calls.extend([1] if run.state.step >= seed_steps else [])
        termination.received = termination.received or len(calls) == stop_after
        return training_step()

    run.trainer.training_step = counted_step
    with pytest.raises(SystemExit) as stop:
        run_algorithm(run, termination)
    assert stop.value.code == 143
    last = (tmp_path / "stopped" / "checkpoints" / "last").resolve()
    state = json.loads((last / "training_state" / "online_state.json").read_text())
    assert state["step"] == seed_steps and state["updates"] == stop_after
    assert state["pending_updates"] == seed_steps - stop_after and state["pending_episode"]["phase"] == "seed"
    rows = list(csv.DictReader(open(tmp_path / "stopped" / "train_log.csv")))
    assert [int(r["step"]) for r in rows] == [EPISODE_LENGTH]  # the block's episode is logged once its updates end

    res = run_cli([f"--config_path={last}/pretrained_model/train_config.json", "--resume=true"])
    assert res.returncode == 0, res.stderr[-4000:]
    for name in ("whole", "stopped"):
        logs[name] = [{k: v for k, v in r.items() if k != "wall_s" and not k.startswith("s_")}
                      for r in csv.DictReader(open(tmp_path / name / "train_log.csv"))]
    assert [r["updates"] for r in logs["stopped"]] == ["0", str(seed_steps), str(seed_steps + EPISODE_LENGTH)]
    assert logs["stopped"] == logs["whole"]
    done = json.loads((tmp_path / "stopped" / "checkpoints" / "last" / "training_state" / "online_state.json")
                      .read_text())
    assert "pending_updates" not in done and "pending_episode" not in done  # the keys older checkpoints have

"""lerobot-gcvrl-sweep: the grid through submitit's local executor for real (tiny runs, a kill and a resume), the
SLURM submission through submitit's own mocked SLURM, and Fig. 3's statistics."""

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
import torch

from lerobot_gcvrl.errors import GridError
from lerobot_gcvrl.machine import cpu_model
from lerobot_gcvrl.scripts.sweep import main as sweep_main
from lerobot_gcvrl.stats import chi2_sf, mean_ci
from lerobot_gcvrl.sweep.gather import Curve, auc, cell_stats, findings, load_results, plot_fig3, write_table
from lerobot_gcvrl.sweep.grid import (CONFIG_DIR, REPO_ROOT, Cell, cell_state, checkpoint_step, make_grid,
                                      task_datasets, train_command, write_marker)
from lerobot_gcvrl.sweep.jobs import SlurmOptions, TrainJob, VIPJob, make_executor, submit_slurm
from tests.figures import line as figure_line, probe_command, probe_env
from tests.online.conftest import EPISODE_LENGTH, IMAGE_SIZE
from tests.online.test_train_loop import TINY_POLICY

TINY_STEPS = 4 * EPISODE_LENGTH


def _tiny_config_dir(tmp_path: Path, dataset: Path) -> Path:
    """configs/door/{a_sparse,b_bc}_cpu.json as make_configs writes them, shrunk to seconds per run."""
    policy = {a.split("=")[0].removeprefix("--policy."): a.split("=")[1] for a in TINY_POLICY}
    policy = {k: (int(v) if v.isdigit() else {"false": False, "true": True}.get(v, v)) for k, v in policy.items()}
    for name, bc in (("a_sparse", False), ("b_bc", True)):
        cfg = {
            "job_name": f"door_{name}_cpu", "seed": 1, "batch_size": 4,
            "dataset": {"repo_id": "local/tiny_door", "root": str(dataset)},
            "env": {"type": "gcvrl_adroit", "task": "door", "image_size": IMAGE_SIZE,
                    "episode_length": EPISODE_LENGTH},
            "policy": policy,
            "online": {"agent_steps": TINY_STEPS, "seed_steps": EPISODE_LENGTH, "bc_steps": 3,
                       "eval_freq": 2 * EPISODE_LENGTH, "eval_episodes": 1, "eval_videos": 0,
                       "save_freq": EPISODE_LENGTH, "bc_pretrain": bc, "use_vip_reward": False,
                       "use_sparse_reward": True, "demo_schedule": "none", "vip_path": None},
        }
        path = tmp_path / "configs" / "door" / f"{name}_cpu.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(cfg))
    return tmp_path / "configs"


def _sweep(args: list[str], figures: Path | None = None, **popen) -> subprocess.Popen:
    """The sweep CLI in a subprocess; with `figures`, what its figures draw is recorded there (tests/figures.py)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    cmd = [sys.executable, "-m", "lerobot_gcvrl.scripts.sweep", *args]
    if figures is not None:
        cmd, env = probe_command(figures, "lerobot_gcvrl.scripts.sweep", *args), probe_env(env)
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **popen)


def _trailing(values: list[float], width: int) -> list[float]:
    return [float(np.mean(values[max(0, i - width + 1) : i + 1])) for i in range(len(values))]


def test_dry_run_prints_vip_jobs_first_and_starts_nothing(tmp_path, capsys):
    root = tmp_path / "sweep"
    assert sweep_main(["run", "--root", str(root), "--tasks", "door", "hammer", "--configs", "a_sparse", "d_balanced",
                       "--seeds", "1", "2", "--results", "none", "--dry-run"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  [")]
    assert [ln.split("]")[0] for ln in lines[:2]] == ["  [vip door", "  [vip hammer"]
    assert len(lines) == 2 + 8
    d_lines = [ln for ln in lines if "d_balanced/seed" in ln]
    assert all(f"--online.vip_path={root / 'vip'}" in ln for ln in d_lines)
    assert not any("--online.vip_path" in ln for ln in lines if "a_sparse/seed" in ln)
    assert "configs/hammer/d_balanced_cpu.json" in d_lines[-1] and "--seed=2" in d_lines[-1]
    assert not (root / "runs").exists()


def test_ceiling_diagnostic_cells_run_without_vip(tmp_path, capsys):
    """--configs oracle_d: issue 11's ceiling runs (configs/<task>/oracle_d_cpu.json) through the same engine, with
    no VIP job and no --online.vip_path; gathered, they get their own row in the table."""
    root = tmp_path / "sweep"
    assert sweep_main(["run", "--root", str(root), "--tasks", "door", "--configs", "oracle_d", "--seeds", "1",
                       "--results", "none", "--dry-run"]) == 0  # (the repo's results/fig3 holds this cell, done)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  [")]
    assert len(lines) == 1 and "configs/door/oracle_d_cpu.json" in lines[0] and "vip" not in lines[0].lower()
    d = tmp_path / "gathered" / "door" / "oracle_d"
    d.mkdir(parents=True)
    (d / "seed_1.csv").write_text("step,success_rate\n1000,0.2\n2000,0.4\n")
    (d / "seed_1.json").write_text(json.dumps({"status": "done"}))
    table = write_table(load_results(tmp_path / "gathered"), {"door": 2000}, tmp_path / "README.md").read_text()
    assert "| door | ceiling: (d) with the simulator's dense reward for VIP | 1 (0) | – | 40 " in table


def test_vip_jobs_train_on_the_demo_set_the_task_configs_name(tmp_path, capsys):
    """The VIP job reads its task's demo dataset from the grid's config files: switching a task's demo set in
    configs/ switches the VIP training too; cells of one task naming different demo sets are refused up front."""
    config_dir = tmp_path / "configs"
    for config in ("a_sparse", "d_balanced"):
        cfg = json.loads((CONFIG_DIR / "door" / f"{config}_cpu.json").read_text())
        cfg["dataset"] = {"repo_id": "someone/other_door_demos", "root": "datasets/other_door_demos"}
        (config_dir / "door").mkdir(parents=True, exist_ok=True)
        (config_dir / "door" / f"{config}_cpu.json").write_text(json.dumps(cfg))
    root = tmp_path / "sweep"
    args = ["run", "--root", str(root), "--config-dir", str(config_dir), "--tasks", "door", "--configs", "a_sparse",
            "d_balanced", "--seeds", "1", "--results", "none", "--dry-run"]
    assert sweep_main(args) == 0
    vip = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  [vip door]"))
    assert f"--dataset {REPO_ROOT / 'datasets' / 'other_door_demos'} " in vip
    assert "--repo-id someone/other_door_demos " in vip and "gcvrl_adroit_door" not in vip
    # The repo's own configs: the shipped door demos, as before.
    cells = make_grid(["door"], ["a_sparse", "d_balanced"], [1])
    assert task_datasets(cells, "cpu") == {"door": {"repo_id": "lerobot_gcvrl/gcvrl_adroit_door",
                                                    "root": "datasets/gcvrl_adroit_door"}}
    # a_sparse still names the other set, d_balanced the shipped one: refused, naming both, nothing started.
    cfg = json.loads((CONFIG_DIR / "door" / "d_balanced_cpu.json").read_text())
    (config_dir / "door" / "d_balanced_cpu.json").write_text(json.dumps(cfg))
    with pytest.raises(GridError, match="door cells name different demo datasets") as err:
        sweep_main(args)
    assert "a_sparse" in str(err.value) and "d_balanced" in str(err.value) and "other_door_demos" in str(err.value)
    assert not root.exists()


def test_grid_rejects_unknown_names():
    with pytest.raises(ValueError, match="Unknown configuration 'f_best'"):
        make_grid(["door"], ["f_best"], [1])
    with pytest.raises(ValueError, match="Unknown task 'relocate'"):
        make_grid(["relocate"], ["a_sparse"], [1])


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_local_sweep_runs_the_grid_and_resumes_a_killed_job(tiny_door_dataset, tmp_path):
    """2 configurations x 2 seeds through submitit's LocalExecutor; one job is killed -9 (with its sweep) after
    its first checkpoint and the same command resumes it from that checkpoint; a third run has nothing to do."""
    config_dir = _tiny_config_dir(tmp_path, tiny_door_dataset)
    root = tmp_path / "sweep"
    grid = ["--root", str(root), "--config-dir", str(config_dir), "--tasks", "door", "--configs", "a_sparse", "b_bc"]
    victim = Cell("door", "b_bc", 1)

    # 1. Only the victim, killed with its whole process tree once it has a checkpoint but before it ends.
    proc = _sweep(["run", *grid, "--seeds", "1", "--configs", "b_bc", "--nice", "0", "--max-parallel", "1"],
                  start_new_session=True)
    deadline = time.time() + 300
    while checkpoint_step(victim.run_dir(root)) is None and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    step_at_kill = checkpoint_step(victim.run_dir(root))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert step_at_kill is not None and step_at_kill < TINY_STEPS, proc.stdout.read()[-3000:]
    # SIGKILL is delivered asynchronously: on a loaded machine the job's process can take a moment to exit after the
    # sweep itself was reaped, and until then its marker rightly says "running".
    deadline = time.time() + 60
    while cell_state(victim, root, "cpu", config_dir=config_dir).status == "running" and time.time() < deadline:
        time.sleep(0.5)
    assert cell_state(victim, root, "cpu", config_dir=config_dir).status == "resumable"
    assert "--resume=true" in train_command(victim, root, "cpu", config_dir=config_dir)

    # 2. The whole grid: the victim resumes, the three others start fresh, two at a time.
    proc = _sweep(["run", *grid, "--seeds", "1", "2", "--nice", "0", "--max-parallel", "2",
                   "--gather-to", str(tmp_path / "fig3")], figures=tmp_path / "figures.json")
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-4000:]
    assert "resumable] " in out and out.count(" new] ") == 3
    for cell in make_grid(["door"], ["a_sparse", "b_bc"], [1, 2]):
        assert cell_state(cell, root, "cpu", config_dir=config_dir).status == "done", cell
        summary = json.loads((cell.run_dir(root) / "summary.json").read_text())
        assert summary["agent_steps"] == TINY_STEPS
    # The resumed run continued from its checkpoint: its train log has each episode once, in order.
    rows = list(csv.DictReader(open(victim.run_dir(root) / "train_log.csv")))
    steps = [int(r["step"]) for r in rows]
    assert steps[-1] == TINY_STEPS and steps == sorted(steps)
    log = (root / "logs" / "door_b_bc_seed_1.log").read_text()
    assert log.count("$ ") == 2 and "--resume=true" in log.split("$ ")[-1]
    # Finished cells keep the buffer of their last checkpoint only (the weights of every checkpoint stay).
    ckpts = victim.run_dir(root) / "checkpoints"
    buffers = sorted(p.parent.parent.name for p in ckpts.glob("[0-9]*/training_state/online_buffer.npz"))
    assert buffers == [f"{TINY_STEPS:06d}"] and len(list(ckpts.glob("[0-9]*/pretrained_model/model.safetensors"))) == 4
    # Gathered eval logs and the figure.
    gathered = sorted(p.relative_to(tmp_path / "fig3").as_posix() for p in (tmp_path / "fig3").rglob("seed_*.csv"))
    assert gathered == [f"door/{c}/seed_{s}.csv" for c in ("a_sparse", "b_bc") for s in (1, 2)]
    assert (tmp_path / "fig3" / "fig3.png").is_file()
    # The figure as drawn after the last job: door's success (top) and dense return (below), each configuration the
    # mean over its two finished seeds of the gathered evals, each seed a trailing mean over 3 evals; (b) starts at
    # step 0 with its BC eval.
    figure = json.loads((tmp_path / "figures.json").read_text())["fig3.png"]
    assert "each seed a trailing mean over 3 evals" in " ".join(figure["suptitle"].split())  # (wrapped)
    success_ax, dense_ax = figure["axes"]
    assert success_ax["title"] == "door" and success_ax["xlim"] == [0, TINY_STEPS]
    assert success_ax["legend"] == ["(a) sparse TD-MPC (n=2)", "(b) + BC pre-training (n=2)"]
    for config, ax_line in (("a_sparse", figure_line(figure, 0, "(a)")), ("b_bc", figure_line(figure, 0, "(b)"))):
        logs = [list(csv.DictReader(open(tmp_path / "fig3" / "door" / config / f"seed_{s}.csv"))) for s in (1, 2)]
        steps = [int(r["step"]) for r in logs[0]]
        assert steps == [int(r["step"]) for r in logs[1]] and steps[-1] == TINY_STEPS
        per_seed = [_trailing([100 * float(r["success_rate"]) for r in log], 3) for log in logs]
        if config == "b_bc":
            bc = [100 * json.loads((tmp_path / "fig3" / "door" / config / f"seed_{s}.json").read_text())["bc_success"]
                  for s in (1, 2)]
            steps, per_seed = [0, *steps], [[b, *v] for b, v in zip(bc, per_seed)]
        assert ax_line["x"] == steps and ax_line["ls"] == "-"
        assert ax_line["y"] == pytest.approx(np.mean(per_seed, axis=0).tolist())
        dense = [_trailing([float(r["avg_dense_return"]) for r in log], 3) for log in logs]
        assert figure_line(figure, 1, config[0].join("()"))["y"] == pytest.approx(np.mean(dense, axis=0).tolist())
    assert dense_ax["title"].startswith("door: dense return")
    assert "| door | (b) + BC pre-training | 2 (0) |" in (tmp_path / "fig3" / "README.md").read_text()

    # 3. Idempotent: nothing left to run, and status lists every cell as done.
    again = subprocess.run([sys.executable, "-m", "lerobot_gcvrl.scripts.sweep", "run", *grid, "--seeds", "1", "2"],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "done 4" in again.stdout and "[door/" not in again.stdout
    status = subprocess.run([sys.executable, "-m", "lerobot_gcvrl.scripts.sweep", "status", *grid, "--seeds", "1",
                             "2"], capture_output=True, text=True, timeout=120)
    assert status.stdout.count(" done ") == 4 and f"{TINY_STEPS}/{TINY_STEPS}" in status.stdout


def test_slurm_submission_through_submitit_mocked_slurm(tmp_path):
    """What SLURM would receive (sbatch script: partition, GPUs, time, array parallelism, dependency on the VIP
    job) via submitit's own mocked sbatch; a real cluster is not tested."""
    from submitit.slurm.test_slurm import mocked_slurm

    root = tmp_path / "sweep"
    cells = make_grid(["door"], ["a_sparse", "d_balanced"], [1, 2])
    jobs = [VIPJob("door", root, task_datasets(cells, "paper")["door"]), *(TrainJob(c, root, "paper") for c in cells)]
    with mocked_slurm():
        ex = make_executor("slurm", root / "submitit", SlurmOptions(partition="gpu", gpus_per_node=1, time_min=600,
                                                                    cpus_per_task=10), max_parallel=3)
        submitted = submit_slurm(jobs, ex)
    assert len(submitted) == 5
    scripts = {p: p.read_text() for p in (root / "submitit").rglob("*submission.sh")}
    assert len(scripts) == 3  # the VIP job, an array of the VIP cells (after it), an array of the others
    for text in scripts.values():
        assert "#SBATCH --partition=gpu" in text and "#SBATCH --time=600" in text
        assert "#SBATCH --gpus-per-node=1" in text and "#SBATCH --cpus-per-task=10" in text
        assert "#SBATCH --job-name=lerobot-gcvrl-sweep" in text
    arrays = [t for t in scripts.values() if "#SBATCH --array=0-1%2" in t]  # parallelism capped at the size
    assert len(arrays) == 2
    assert sum("#SBATCH --dependency=afterok:" in t for t in arrays) == 1
    # The job the d_balanced array runs is the paper-scale config with the sweep's VIP weights.
    cmd = TrainJob(Cell("door", "d_balanced", 2), root, "paper").command()
    assert cmd[1:3] == ["-m", "lerobot_gcvrl.scripts.train"]
    assert cmd[3].endswith("configs/door/d_balanced.json") and f"--online.vip_path={root / 'vip' / 'door'}" in cmd


def _curve(values, finished=True, every=1000):
    return Curve([every * (i + 1) for i in range(len(values))], list(values), finished)


def test_statistics_of_the_figure_and_table(tmp_path, saved_figures):
    c1, c2, c3 = _curve([0, 10, 30, 40]), _curve([0, 20, 50, 60]), _curve([10, 20, 40, 50])
    m, h = mean_ci([40, 60, 50])
    assert m == pytest.approx(50) and h == pytest.approx(4.303 * 10 / np.sqrt(3))
    assert auc(_curve([100, 100]), 2000) == pytest.approx(75.0)  # (0 -> 100 over the first 1K, then 100) / 2K
    s = cell_stats([c1, c2, c3, _curve([0, 0], finished=False)], budget=4000)
    assert s.n == 3 and s.final[0] == pytest.approx(50) and s.half[0] == pytest.approx(50 / 3)
    # At 20K (an eval every 1K) "at the end" pools 18K-20K and "at half budget" 8K-10K: one lucky eval is diluted.
    spike = _curve([0] * 17 + [0, 0, 30])
    late = _curve([0] * 7 + [10, 20, 30] + [0] * 10)
    s20 = cell_stats([spike, late], budget=20000)
    assert s20.finals == pytest.approx([10, 0]) and s20.half[0] == pytest.approx(10)
    stats = {("door", "a_sparse"): cell_stats([_curve([0, 0]), _curve([0, 0])], 2000),
             ("door", "b_bc"): cell_stats([_curve([0, 10]), _curve([0, 0])], 2000),
             ("door", "c_vip"): cell_stats([_curve([0, 10]), _curve([0, 0])], 2000),
             ("door", "d_balanced"): cell_stats([_curve([30, 60]), _curve([40, 70])], 2000)}
    verdicts = dict((f, v) for f, v, *_ in findings(stats))
    assert verdicts["sparse TD-MPC (a) fails"] == "reproduced"
    assert verdicts["BC pre-training (b) is marginal"] == "reproduced"
    assert verdicts["balanced sampling (d) is critical"] == "reproduced"
    assert verdicts["VIP (c) strongly helps hammer"] == "not yet measurable"
    # Both at 0 % on every seed: consistent with "marginal", and the verdict says that both are at 0 %.
    zeros = {k: cell_stats([_curve([0, 0]), _curve([0, 0])], 2000) for k in [("door", "a_sparse"), ("door", "b_bc")]}
    assert dict((f, v) for f, v, *_ in findings(zeros))["BC pre-training (b) is marginal"] == (
        "reproduced, both at 0 % (every seed of both)")
    # Files in the gathered layout -> figure + table.
    for (cfg, seed), curve in {("a_sparse", 1): c1, ("a_sparse", 2): c2, ("d_balanced", 1): c3}.items():
        d = tmp_path / "door" / cfg
        d.mkdir(parents=True, exist_ok=True)
        with open(d / f"seed_{seed}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["step", "success_rate"])
            w.writerows([(st, v / 100) for st, v in zip(curve.steps, curve.success)])
        (d / f"seed_{seed}.json").write_text(json.dumps({"status": "done" if cfg == "a_sparse" else "running"}))
    results = load_results(tmp_path)
    assert plot_fig3(results, tmp_path / "fig3.png").is_file()
    figure = saved_figures["fig3.png"]
    assert [ax["title"] for ax in figure["axes"]] == ["door", "hammer", "pen"]  # every Fig. 3 panel, one row
    assert [ax["texts"] for ax in figure["axes"][1:]] == [["no runs yet"]] * 2
    door = figure["axes"][0]
    assert door["legend"] == ["(a) sparse TD-MPC (n=2)", "(d) + balanced sampling (n=1, unfinished)"]
    a, d = figure_line(figure, 0, "(a)"), figure_line(figure, 0, "(d)")
    assert a["x"] == d["x"] == [1000, 2000, 3000, 4000]
    assert a["y"] == pytest.approx([0, 15, 40, 50]) and a["ls"] == "-"  # the mean of the two finished seeds
    assert d["y"] == pytest.approx([10, 20, 40, 50]) and d["ls"] == "--"  # the one running seed, dashed
    half = 12.706 * np.std([c1.success, c2.success], axis=0, ddof=1) / np.sqrt(2)  # Student-t, 1 dof
    (ci,) = door["collections"]  # only (a) has two seeds to shade a CI from
    assert (ci["ymin"], ci["ymax"]) == pytest.approx((min(np.array(a["y"]) - half), max(np.array(a["y"]) + half)))
    assert door["ylabel"] == "eval success (%)" and door["xlabel"] == "agent steps"
    table = write_table(results, {"door": 4000}, tmp_path / "README.md").read_text()
    assert "| door | (a) sparse TD-MPC | 2 (0) | – | 50 ± " in table  # no BC eval: (a) starts from scratch
    assert "| door | (d) + balanced sampling | 0 (1) | – |" in table
    assert "stability.md" not in table  # linked only where the checkpoint re-evals exist
    (tmp_path / "stability.md").write_text("# re-evals\n")
    assert "[stability.md](stability.md)" in write_table(results, {"door": 4000}, tmp_path / "README.md").read_text()


def test_dense_return_and_bc_start_are_drawn_and_tabled_where_the_logs_have_them(tmp_path):
    """The eval log's avg_dense_return (the simulator's shaped reward, measured only) gets the figure's second row and
    the table's last column, pooled over the evals at the end like success; logs without it keep a '–'. So does the
    'after BC' column for runs whose state file has no BC eval."""
    for cfg, dense in {"a_sparse": [-40, -38, -36], "e_vip_only": [-40, -10, -5]}.items():
        d = tmp_path / "door" / cfg
        d.mkdir(parents=True)
        rows = [(1000 * (i + 1), 0.0, v) for i, v in enumerate(dense)]
        (d / "seed_1.csv").write_text("step,success_rate,avg_dense_return\n"
                                      + "".join(f"{s},{r},{v}\n" for s, r, v in rows))
        (d / "seed_1.json").write_text(json.dumps({"status": "done"}))
    (tmp_path / "door" / "b_bc").mkdir()
    (tmp_path / "door" / "b_bc" / "seed_1.csv").write_text("step,success_rate\n1000,0.0\n2000,0.1\n3000,0.0\n")
    (tmp_path / "door" / "b_bc" / "seed_1.json").write_text(json.dumps({"status": "done", "bc_success": 0.2}))
    results = load_results(tmp_path)
    assert results[("door", "e_vip_only")][0].dense == [-40, -10, -5]
    assert results[("door", "b_bc")][0].dense is None
    s = cell_stats(results[("door", "e_vip_only")], budget=3000)  # 'at the end' of 3K pools 2.7K-3K: the 3K eval
    assert s.dense_final[0] == pytest.approx(-5)
    s = cell_stats(results[("door", "e_vip_only")] + results[("door", "a_sparse")], budget=3000)
    assert s.dense_final[0] == pytest.approx(-20.5)  # mean of the two seeds' -5 and -36
    table = write_table(results, {"door": 3000}, tmp_path / "README.md").read_text()
    assert "| door | (e) (d) without sparse reward | 1 (0) | – | 0 | 0 | 0 | -5 |" in table
    # The BC policy's eval before the online phase (20 %) beside where online training took it (0 % at the end).
    assert "| door | (b) + BC pre-training | 1 (0) | 20 | 0 | 0 | 3 | – |" in table
    e_row = next(ln for ln in table.splitlines() if ln.startswith("| VIP-only (e)"))
    assert e_row.endswith("| door e 0 % (n=1) | door e -5 (n=1) |")  # beside the success evidence, not its verdict
    a_row = next(ln for ln in table.splitlines() if ln.startswith("| sparse TD-MPC (a) fails"))
    assert a_row.endswith("| door a -36 (n=1) |")
    from PIL import Image

    two_rows = plot_fig3(results, tmp_path / "fig3.png")
    w, h = Image.open(two_rows).size
    assert h > 0.45 * w  # 3 panels wide, 2 rows high (one row: ~0.25)
    from lerobot_gcvrl.online.plots import pyplot
    from lerobot_gcvrl.sweep.gather import _draw_cells

    ax = pyplot().subplots()[1]
    _draw_cells(ax, "door", results, "success")
    lines = {ln.get_label().split(" (n=")[0]: ln for ln in ax.get_lines()}
    assert list(lines["(b) + BC pre-training"].get_xdata()[:2]) == [0, 1000]  # from the BC eval on
    assert lines["(b) + BC pre-training"].get_ydata()[0] == pytest.approx(20)
    assert lines["(a) sparse TD-MPC"].get_xdata()[0] == 1000  # no BC phase: nothing at step 0


def test_figure_smooths_each_seed_over_trailing_evals_and_keeps_the_bc_start(tmp_path, monkeypatch, saved_figures):
    """10-episode evals swing +-13 points by chance, so the figure draws each seed's trailing mean over 3 evals (what
    the table's 'at end' pools) before averaging seeds; the BC eval at step 0 stays as measured, and --smooth 1
    draws the raw evals."""
    from lerobot_gcvrl.online.plots import pyplot
    from lerobot_gcvrl.sweep.gather import _draw_cells, trailing_mean

    assert trailing_mean([0, 30, 0, 60], 3) == pytest.approx([0, 15, 10, 30])
    assert trailing_mean([0, 30], 1) == [0, 30]
    with pytest.raises(ValueError, match="at least|>= 1"):
        trailing_mean([0.0], 0)
    out = tmp_path / "fig3"
    d = out / "door" / "b_bc"
    d.mkdir(parents=True)
    for seed, rates in {1: [0.0, 0.3, 0.0, 0.6], 2: [0.0, 0.0, 0.3, 0.0]}.items():
        (d / f"seed_{seed}.csv").write_text("step,success_rate\n" + "".join(
            f"{1000 * (i + 1)},{r}\n" for i, r in enumerate(rates)))
        (d / f"seed_{seed}.json").write_text(json.dumps({"status": "done", "bc_success": 0.1 * seed}))
    results = load_results(out)
    ax = pyplot().subplots()[1]
    _draw_cells(ax, "door", results, "success", smooth=3)
    line = ax.get_lines()[0]
    assert list(line.get_xdata()) == [0, 1000, 2000, 3000, 4000]
    # step 0: BC evals 10 and 20; then seed 1 smoothed [0, 15, 10, 30], seed 2 [0, 0, 10, 10]
    assert list(line.get_ydata()) == pytest.approx([15, 0, 7.5, 10, 20])
    ax = pyplot().subplots()[1]
    _draw_cells(ax, "door", results, "success")  # default: raw
    assert list(ax.get_lines()[0].get_ydata()) == pytest.approx([15, 0, 15, 15, 30])
    # The CLI: smoothed by default and says so in the title; a width below 1 is refused before anything is copied.
    import lerobot_gcvrl.scripts.sweep as sweep_cli

    drawn = []
    monkeypatch.setattr(sweep_cli, "plot_fig3", lambda *a, **kw: drawn.append(kw) or plot_fig3(*a, **kw))
    root = tmp_path / "sweep"
    assert sweep_main(["gather", "--root", str(root), "--out", str(out), "--tasks", "door"]) == 0
    assert drawn[-1]["smooth"] == 3 and "each seed a trailing mean over 3 evals" in drawn[-1]["title"]
    assert (out / "fig3.png").is_file()
    (door,) = saved_figures["fig3.png"]["axes"]  # the folder's one task, its evals smoothed over 3 as above
    assert door["title"] == "door" and door["legend"] == ["(b) + BC pre-training (n=2)"]
    assert figure_line(saved_figures["fig3.png"], 0, "(b)")["y"] == pytest.approx([15, 0, 7.5, 10, 20])
    assert "each seed a trailing mean over 3 evals" in " ".join(saved_figures["fig3.png"]["suptitle"].split())
    assert sweep_main(["gather", "--root", str(root), "--out", str(out), "--smooth", "1"]) == 0
    assert drawn[-1]["smooth"] == 1 and "raw evals" in drawn[-1]["title"]
    assert figure_line(saved_figures["fig3.png"], 0, "(b)")["y"] == pytest.approx([15, 0, 15, 15, 30])
    with pytest.raises(SystemExit, match="--smooth must be at least 1"):
        sweep_main(["gather", "--root", str(root), "--out", str(out), "--smooth", "0"])


def test_stability_tells_eval_noise_from_a_swinging_policy():
    from lerobot_gcvrl.sweep.gather import stability

    assert chi2_sf(3.841, 1) == pytest.approx(0.05, abs=1e-3) and chi2_sf(18.307, 10) == pytest.approx(0.05, abs=1e-3)
    # Session 2's door (d) run, 20K-30K: 0-40 % between evals, yet consistent with one rate over 10 episodes each.
    noisy = _curve([0, 10, 0, 10, 30, 0, 20, 10, 0, 40, 20])
    st = stability(noisy, start=0)
    assert st.evals == 11 and st.mean == pytest.approx(100 * 14 / 110) and 0.05 < st.p_value < 0.2
    # A policy that really alternates between solving and not is flagged.
    swinging = _curve([0, 90, 0, 100, 0, 90, 10, 100])
    assert stability(swinging, start=0).p_value < 1e-6
    assert stability(_curve([0, 0, 0]), start=0).p_value == 1.0


def test_nice_also_lowers_the_session_under_autogroup_scheduling(tmp_path):
    """--nice must make the sweep yield to other sessions: under autogroup scheduling a plain `nice` only orders
    processes inside one session, so the job also raises its session's autogroup nice (in a new session here, so
    the test runner's own priority is untouched)."""
    import subprocess
    import sys

    from lerobot_gcvrl.sweep.jobs import lower_session_priority

    autogroup = Path("/proc/self/autogroup")
    if not autogroup.exists():
        assert lower_session_priority(5) is False  # no autogroups: a no-op, no error
        return
    code = ("from lerobot_gcvrl.sweep.jobs import lower_session_priority; import pathlib; "
            "ok = lower_session_priority(7); print(ok, pathlib.Path('/proc/self/autogroup').read_text().split()[-1])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, start_new_session=True,
                         timeout=120)
    if out.stdout.split()[:1] == ["False"]:
        pytest.skip("this kernel has autogroups but does not let a session change its nice")
    assert out.stdout.split() == ["True", "7"], out.stderr
    assert lower_session_priority(3, autogroup=tmp_path / "missing" / "autogroup") is False


def test_gather_over_a_subset_keeps_every_task_of_the_folder(tmp_path, capsys):
    """`gather --tasks door --configs oracle_d` into a folder that already holds other tasks' logs (an earlier full
    gather) rebuilds the whole table, with a budget for every task in it (it raised KeyError: 'pen')."""
    out = tmp_path / "fig3"
    for task, cfg in (("pen", "b_bc"), ("hammer", "a_sparse")):
        d = out / task / cfg
        d.mkdir(parents=True)
        (d / "seed_1.csv").write_text("step,success_rate\n1000,0.0\n")
        (d / "seed_1.json").write_text(json.dumps({"status": "running"}))
    assert sweep_main(["gather", "--root", str(tmp_path / "sweep"), "--out", str(out), "--tasks", "door",
                       "--configs", "oracle_d"]) == 0
    table = (out / "README.md").read_text()
    assert "| pen | (b) + BC pre-training | 0 (1) |" in table and "| hammer | (a) sparse TD-MPC | 0 (1) |" in table


def test_cells_finished_in_committed_results_are_not_rerun_on_a_fresh_machine(tmp_path, capsys):
    """A new machine has no sweep root, but results/fig3 (committed) holds the finished cells: `run` skips those and
    starts the rest; a gathered run that was still in progress, or that stopped short of the budget, is rerun."""
    results = tmp_path / "fig3"
    for seed, status, step in ((1, "done", 20000), (2, "running", 8000), (3, "done", 10000)):
        d = results / "hammer" / "a_sparse"
        d.mkdir(parents=True, exist_ok=True)
        (d / f"seed_{seed}.csv").write_text(f"step,success_rate\n{step},0.1\n")
        (d / f"seed_{seed}.json").write_text(json.dumps({"status": status, "checkpoint_step": step,
                                                          "target_steps": 20000}))
    args = ["--root", str(tmp_path / "sweep"), "--tasks", "hammer", "--configs", "a_sparse", "--seeds", "1", "2", "3",
            "--results", str(results)]
    assert sweep_main(["run", *args, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "done 1, running 0, resumable 0, new 2" in out
    jobs = [ln for ln in out.splitlines() if ln.startswith("  [")]
    assert [ln.split()[0] for ln in jobs] == ["[hammer/a_sparse/seed_2", "[hammer/a_sparse/seed_3"]
    assert sweep_main(["status", *args]) == 0
    seed_1 = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("hammer/a_sparse/seed_1"))
    assert "done" in seed_1 and "10% @ 20000" in seed_1 and str(results / "hammer" / "a_sparse") in seed_1
    assert sweep_main(["run", *args[:-2], "--results", "none", "--dry-run"]) == 0
    assert "done 0, running 0, resumable 0, new 3" in capsys.readouterr().out


def _fake_checkpoint(run_dir: Path, step: int) -> None:
    """The files a cell's state is read from: a `last` checkpoint at `step` (nothing to resume from for real)."""
    ckpt = run_dir / "checkpoints" / "last"
    (ckpt / "pretrained_model").mkdir(parents=True)
    (ckpt / "pretrained_model" / "train_config.json").write_text("{}")
    (ckpt / "training_state").mkdir()
    (ckpt / "training_state" / "training_step.json").write_text(json.dumps({"step": step}))


def test_jobs_checkpoint_every_10_minutes_of_wall_clock_unless_told_otherwise(tmp_path, capsys):
    """Every train command, fresh or resumed, carries --online.save_every_min (default 10, so a killed job loses at
    most ~10 min however slow the machine); --save-every-min 0 leaves the config's step cadence alone."""
    root = tmp_path / "sweep"
    _fake_checkpoint(Cell("hammer", "a_sparse", 2).run_dir(root), 4000)
    grid = ["--root", str(root), "--tasks", "hammer", "--configs", "a_sparse", "--seeds", "1", "2", "--results",
            "none", "--dry-run"]
    assert sweep_main(["run", *grid]) == 0
    jobs = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  [hammer")]
    assert len(jobs) == 2 and all(ln.endswith(" --online.save_every_min=10") for ln in jobs)
    assert "--resume=true" in jobs[0] and "--seed=1" in jobs[1]
    assert sweep_main(["run", *grid, "--save-every-min", "0"]) == 0
    assert "save_every_min" not in capsys.readouterr().out


def test_interrupted_cells_start_first_then_new_ones_in_the_order_asked(tmp_path, capsys):
    """`run` resumes interrupted cells before it starts new ones (their buffers are on disk); new cells follow the
    order of --configs and --seeds as given, so a sweep can put the cells it needs first."""
    root = tmp_path / "sweep"
    _fake_checkpoint(Cell("hammer", "a_sparse", 2).run_dir(root), 4000)
    assert sweep_main(["run", "--root", str(root), "--tasks", "hammer", "--configs", "b_bc", "a_sparse", "--seeds",
                       "2", "1", "--results", "none", "--dry-run"]) == 0
    jobs = [ln.split()[0] for ln in capsys.readouterr().out.splitlines() if ln.startswith("  [hammer")]
    assert jobs == ["[hammer/a_sparse/seed_2", "[hammer/b_bc/seed_2", "[hammer/b_bc/seed_1", "[hammer/a_sparse/seed_1"]


def test_deadline_starts_only_cells_that_can_finish(tmp_path, capsys):
    """--deadline-min: a cell starts only if its remaining steps at its measured rate (its own recent train log, else
    its finished siblings' on this CPU, else this root's runs') fit before the deadline; the dry run shows each
    estimate."""
    root, results = tmp_path / "sweep", tmp_path / "fig3"
    resumable = Cell("hammer", "a_sparse", 7)
    run_dir = resumable.run_dir(root)
    _fake_checkpoint(run_dir, 4000)
    rows = ["step,wall_s,phase"] + [f"{s},{s / 5:.1f},tdmpc" for s in range(3000, 4600, 125)]  # 5 agent steps/s
    (run_dir / "train_log.csv").write_text("\n".join(rows) + "\n")
    (results / "hammer" / "a_sparse").mkdir(parents=True)
    (results / "hammer" / "a_sparse" / "seed_1.json").write_text(json.dumps(
        {"status": "done", "checkpoint_step": 20000, "target_steps": 20000, "agent_steps_per_s": 2.0,
         "machine": {"cpu": cpu_model(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability()}}))
    (results / "hammer" / "a_sparse" / "seed_1.csv").write_text("step,success_rate\n20000,0.0\n")
    (results / "hammer" / "a_sparse" / "seed_2.json").write_text(json.dumps(  # another CPU's rate: not counted
        {"status": "done", "checkpoint_step": 20000, "target_steps": 20000, "agent_steps_per_s": 20.0,
         "machine": {"cpu": "some other CPU"}}))
    (results / "hammer" / "a_sparse" / "seed_2.csv").write_text("step,success_rate\n20000,0.0\n")
    (results / "hammer" / "a_sparse" / "seed_3.json").write_text(json.dumps(  # same model name, other ISA: neither
        {"status": "done", "checkpoint_step": 20000, "target_steps": 20000, "agent_steps_per_s": 20.0,
         "machine": {"cpu": cpu_model(), "torch_cpu_capability": "some other ISA"}}))
    (results / "hammer" / "a_sparse" / "seed_3.csv").write_text("step,success_rate\n20000,0.0\n")
    args = ["--root", str(root), "--tasks", "hammer", "--configs", "a_sparse", "--seeds", "7", "8",
            "--results", str(results), "--nice", "0"]
    assert sweep_main(["run", *args, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "[hammer/a_sparse/seed_7 resumable (~53 min to finish)]" in out  # 16000 steps at 5 /s
    assert "[hammer/a_sparse/seed_8 new (~167 min to finish)]" in out  # 20000 steps at the sibling's 2 /s
    assert sweep_main(["status", *args[:-2]]) == 0  # the work left: (53 + 167) min of one core, 2 at once
    left = "left: 2 cells, ~3.7 core-hours at the rates measured on this CPU; ~1.8 h with 2 at once"
    assert left in capsys.readouterr().out
    assert sweep_main(["run", *args, "--deadline-min", "30"]) == 0
    out = capsys.readouterr().out
    assert "hammer/a_sparse/seed_7: skipped, needs ~53 min, 30 min left before the deadline" in out
    assert "hammer/a_sparse/seed_8: skipped, needs ~167 min, 30 min left before the deadline" in out
    assert not (root / "logs").exists()  # nothing was started
    # No sibling ran on this CPU: a new cell is estimated at the rate of this root's runs (seed 7's 5 /s).
    (results / "hammer" / "a_sparse" / "seed_1.json").unlink()
    assert sweep_main(["run", *args, "--dry-run"]) == 0
    assert "[hammer/a_sparse/seed_8 new (~67 min to finish)]" in capsys.readouterr().out
    # A finished run of another configuration counts with its whole-run rate (2.5 /s), not its last episodes' (5 /s).
    finished = Cell("hammer", "b_bc", 1).run_dir(root)
    finished.mkdir(parents=True)
    (finished / "train_log.csv").write_text("\n".join(rows) + "\n")
    (finished / "summary.json").write_text(json.dumps({"agent_steps": 20000, "agent_steps_per_s": 2.5}))
    assert sweep_main(["run", *args, "--dry-run"]) == 0
    assert "[hammer/a_sparse/seed_8 new (~89 min to finish)]" in capsys.readouterr().out  # 20000 steps at 3.75 /s


def test_gather_marks_unfinished_runs_of_a_lost_machine(tmp_path, capsys):
    """A run gathered while in progress whose folder is gone (the machine was replaced) can never resume: gather
    marks it lost and keeps its partial eval log; finished runs and runs present under the root stay as they are."""
    out, root = tmp_path / "fig3", tmp_path / "sweep"
    for seed, status in ((1, "done"), (2, "running"), (3, "resumable")):
        d = out / "hammer" / "a_sparse"
        d.mkdir(parents=True, exist_ok=True)
        (d / f"seed_{seed}.csv").write_text("step,success_rate\n1000,0.0\n")
        (d / f"seed_{seed}.json").write_text(json.dumps({"status": status, "checkpoint_step": 1000}))
    Cell("hammer", "a_sparse", 3).run_dir(root).mkdir(parents=True)  # still here: may resume
    assert sweep_main(["gather", "--root", str(root), "--out", str(out), "--tasks", "hammer", "--configs",
                       "a_sparse", "--seeds", "1", "2", "3", "--results", "none"]) == 0
    status = {s: json.loads((out / "hammer" / "a_sparse" / f"seed_{s}.json").read_text())["status"] for s in (1, 2, 3)}
    assert status == {1: "done", 2: "lost", 3: "resumable"}
    assert (out / "hammer" / "a_sparse" / "seed_2.csv").is_file()
    assert "| hammer | (a) sparse TD-MPC | 1 (2) |" in (out / "README.md").read_text()  # 1 finished, 2 unfinished


def test_gather_leaves_the_state_file_of_an_unchanged_cell_alone(tmp_path):
    """Regathering a cell whose state has not changed keeps its seed_<n>.json byte for byte (its "gathered" time
    too), so committing results/fig3 after each gather shows only the cells that moved."""
    from lerobot_gcvrl.sweep.gather import gather
    from lerobot_gcvrl.sweep.grid import CellState

    root, out, cell = tmp_path / "sweep", tmp_path / "fig3", Cell("door", "a_sparse", 1)
    cell.run_dir(root).mkdir(parents=True)
    (cell.run_dir(root) / "eval_log.csv").write_text("step,wall_s,phase,success_rate\n1000,5.0,step,0.1\n")
    info = out / "door" / "a_sparse" / "seed_1.json"
    gather([cell], {cell: CellState("resumable", 1000, 20000)}, root, out)
    info.write_text(info.read_text().replace('"gathered": "', '"gathered": "earlier '))
    before = info.read_text()
    gather([cell], {cell: CellState("resumable", 1000, 20000)}, root, out)
    assert info.read_text() == before
    gather([cell], {cell: CellState("resumable", 2000, 20000)}, root, out)  # moved on: rewritten
    assert json.loads(info.read_text())["checkpoint_step"] == 2000 and "earlier" not in info.read_text()


def test_gather_keeps_a_grid_to_its_budget_when_a_run_is_extended_past_it(tmp_path):
    """A finished 2K cell resumed toward 4K by another `run --agent-steps 4000`: the 2K grid's folder keeps the evals
    up to 2K (an eval landing a few steps past the mark included), the 4K extension's folder gets them all."""
    from lerobot_gcvrl.sweep.gather import gather
    from lerobot_gcvrl.sweep.grid import CellState

    root, cell = tmp_path / "sweep", Cell("door", "d_balanced", 2)
    cell.run_dir(root).mkdir(parents=True)
    (cell.run_dir(root) / "eval_log.csv").write_text("step,wall_s,phase,success_rate\n" + "".join(
        f"{s},5.0,step,0.1\n" for s in (1000, 2050, 3000, 4000)))
    gather([cell], {cell: CellState("done", 2000, 2000)}, root, tmp_path / "fig3")
    gather([cell], {cell: CellState("running", 3000, 4000)}, root, tmp_path / "ext")
    grid, ext = (load_results(tmp_path / d)[("door", "d_balanced")][0] for d in ("fig3", "ext"))
    assert grid.steps == [1000, 2050] and grid.finished
    assert ext.steps == [1000, 2050, 3000, 4000] and not ext.finished
    from PIL import Image

    w, h = Image.open(plot_fig3(load_results(tmp_path / "ext"), tmp_path / "ext.png", budgets={"door": 4000})).size
    assert h > 0.6 * w  # the one task's panel, not three with two empty (a three-panel row: ~0.25)


def test_status_shows_where_a_running_job_is_now(tmp_path, capsys):
    """A running cell's checkpoint lags by up to save_freq steps: status also shows its latest logged step."""
    root, cell = tmp_path / "sweep", Cell("door", "c_vip", 1)
    run_dir = cell.run_dir(root)
    ckpt = run_dir / "checkpoints" / "last"
    (ckpt / "pretrained_model").mkdir(parents=True)
    (ckpt / "pretrained_model" / "train_config.json").write_text("{}")
    (ckpt / "training_state").mkdir()
    (ckpt / "training_state" / "training_step.json").write_text(json.dumps({"step": 6000}))
    (run_dir / "train_log.csv").write_text("step,episode,wall_s,phase\n7600,76,10.0,tdmpc\n7700,77,50.0,tdmpc\n")
    write_marker(run_dir)  # this process stands in for the job
    state = cell_state(cell, root, "cpu")
    assert (state.status, state.step, state.live_step) == ("running", 6000, 7700)
    assert sweep_main(["status", "--root", str(root), "--tasks", "door", "--configs", "c_vip", "--seeds", "1",
                       "--results", "none"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("door/c_vip/seed_1"))
    assert line.split()[1:4] == ["running", "6000/20000", "–"] and line.split()[-1] == "7700"
    # The same job past the 20K budget, extending the finished run toward 40K (`run --agent-steps 40000`): done for
    # the 20K grid, running for the 40K one.
    (ckpt / "training_state" / "training_step.json").write_text(json.dumps({"step": 24000}))
    assert cell_state(cell, root, "cpu").status == "done"
    assert cell_state(cell, root, "cpu", agent_steps=40000).status == "running"


def test_cells_run_by_another_sweep_command_count_against_max_parallel(tmp_path, capsys):
    """A second `run` on the same root while the first one's cells run (e.g. a follow-up queued behind it) waits for
    them instead of starting more jobs than --max-parallel cores; it starts as soon as they end."""
    import threading

    from lerobot_gcvrl.sweep.grid import cells_running_here, clear_marker
    from lerobot_gcvrl.sweep.jobs import run_local

    root = tmp_path / "sweep"
    other = Cell("door", "a_sparse", 1).run_dir(root)
    write_marker(other)  # this process stands in for the other command's job
    assert cells_running_here(root) == {other}

    class Done:
        def done(self):
            return True

        def result(self):
            return "ok"

    class Executor:  # stands in for submitit's local executor: records when each job was submitted
        submitted: list[float] = []

        def submit(self, item):
            self.submitted.append(time.monotonic())
            return Done()

    ex = Executor()
    job = TrainJob(Cell("door", "b_bc", 1), root)
    freed_at = []

    def other_job_ends():
        time.sleep(1.0)
        freed_at.append(time.monotonic())
        clear_marker(other)

    threading.Thread(target=other_job_ends).start()
    assert run_local([job], ex, max_parallel=1, poll_s=0.1, root=root) == ["ok"]
    assert len(ex.submitted) == 1 and ex.submitted[0] >= freed_at[0]
    assert "1 cell(s) already running under" in capsys.readouterr().out
    # With a free core beside the other job, it starts at once; without `root`, nothing else is counted.
    write_marker(other)
    ex.submitted.clear()
    start = time.monotonic()
    assert run_local([job], ex, max_parallel=2, poll_s=0.1, root=root) == ["ok"]
    assert ex.submitted[0] - start < 0.5
    assert run_local([job], ex, max_parallel=1, poll_s=0.1) == ["ok"]


def test_two_sweep_commands_starting_at_once_never_exceed_max_parallel(tmp_path):
    """Two `run` commands on one root (e.g. seeds 1-2 and seeds 3-4, each with a cell to start): a new job writes its
    marker only seconds after it is submitted (process start, imports), and in that gap the other command would
    see a free core too. The launch lock holds each command's count-and-start until its jobs have written theirs."""
    import threading

    from lerobot_gcvrl.sweep.grid import clear_marker
    from lerobot_gcvrl.sweep.jobs import run_local

    root = tmp_path / "sweep"
    live, peak, lock = [0], [0], threading.Lock()

    class Job:  # a job process: starts up, writes its marker, runs, clears it
        def __init__(self, item):
            self.finished = False
            threading.Thread(target=self.run, args=(item.cell.run_dir(item.root),)).start()

        def run(self, run_dir):
            with lock:
                live[0] += 1
                peak[0] = max(peak[0], live[0])
            time.sleep(0.3)  # start-up before the marker exists
            write_marker(run_dir)
            time.sleep(0.5)
            with lock:
                live[0] -= 1
            clear_marker(run_dir)
            self.finished = True

        def done(self):
            return self.finished

        def result(self):
            return "ok"

    class Executor:
        def submit(self, item):
            return Job(item)

    out = {}

    def command(name, seeds):
        jobs = [TrainJob(Cell("door", "a_sparse", s), root) for s in seeds]
        out[name] = run_local(jobs, Executor(), max_parallel=1, poll_s=0.05, root=root)

    threads = [threading.Thread(target=command, args=(n, s)) for n, s in (("first", [1, 2]), ("second", [3, 4]))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert out == {"first": ["ok", "ok"], "second": ["ok", "ok"]}
    assert peak[0] == 1


def test_a_longer_door_only_grid_is_tabled_at_its_marks_and_its_own_budget(tmp_path):
    """The door-50K grid (20 episodes per eval every 2500 steps): success at 20K, 30K, 40K, 50K pooled like 'at end',
    running seeds counted up to where they got; only door's budget and door's findings; the eval size as logged."""
    steps = list(range(2500, 50_001, 2500))
    done = Curve(steps, [5.0 * (i // 4) for i in range(len(steps))], True, 20, 1)  # 0 until 10K, then +5 per 10K
    running = Curve(steps[:13], [10.0] * 13, False, 20, 2)  # at 32.5K
    grid = ("a_sparse", "c_vip", "d_balanced", "e_vip_only")
    table = write_table({("door", "d_balanced"): [done, running]}, {"door": 50_000}, tmp_path / "README.md",
                        configs=grid).read_text()
    row = next(line for line in table.splitlines() if line.startswith("| door | (d)") and "(n=" in line)
    cells = [c.strip() for c in row.strip("|").split("|")][2:]
    # 20K: seed 1 pools its evals at 15K-20K (5, 5, 5), seed 2 has 10: 7.5 ± t; 40K and 50K: seed 1 alone
    assert cells[0].endswith("(n=2)") and cells[0].startswith("8 ± ")
    assert cells[1].endswith("(n=2)") and cells[2] == "15 (n=1)" and cells[3] == "20 (n=1)"
    assert "budget per task: door 50K agent steps" in table and "hammer" not in table
    assert "(at 50K: the evals from 45K to 50K), not one 20-episode eval" in table
    assert "| VIP-only (e) reaches satisfactory success on door" in table
    # The grid's own configurations name its findings: (b) is not in it, so "BC pre-training is marginal" is not
    # listed; (a) runs one seed, which "fails" is judged on and says so.
    sparse = Curve(steps, [0.0] * len(steps), True, 20, 1)
    table = write_table({("door", "d_balanced"): [done, running], ("door", "a_sparse"): [sparse]}, {"door": 50_000},
                        tmp_path / "README.md", configs=grid).read_text()
    assert "BC pre-training (b) is marginal" not in table
    assert "| sparse TD-MPC (a) fails | reproduced (on 1 seed) | door a 0 % (n=1) |" in table
    assert "| balanced sampling (d) is critical | not yet measurable |" in table


def test_a_grid_of_one_configuration_has_no_findings_table(tmp_path):
    """Hammer (d) alone to 50K compares nothing the paper claims: no findings table, not an empty one."""
    steps = list(range(2500, 50_001, 2500))
    curves = [Curve(steps, [0.0] * len(steps), True, 20, 1)]
    table = write_table({("hammer", "d_balanced"): curves}, {"hammer": 50_000}, tmp_path / "README.md",
                        configs=("d_balanced",)).read_text()
    assert "paper's finding" not in table
    assert "| hammer | (d) + balanced sampling | 0 (n=1) |" in table  # the marks table is still there


def test_a_hand_written_header_md_replaces_the_generated_title_and_survives_regathering(tmp_path):
    curves = [Curve([1000, 2000], [0.0, 10.0], True, 10, 1)]
    (tmp_path / "header.md").write_text("# Door to 50K\n\nDoor (d) solves X % at 50K (2026-12-24, 2-core EPYC).\n")
    for _ in range(2):
        table = write_table({("door", "d_balanced"): curves}, {"door": 2000}, tmp_path / "README.md",
                            header="# Fig. 3 at cpu scale\n\nWritten by gather.").read_text()
    top = "# Door to 50K\n\nDoor (d) solves X % at 50K (2026-12-24, 2-core EPYC).\n\nWritten by gather."
    assert table.startswith(top)
    assert "Fig. 3 at cpu scale" not in table and table.count("Door (d) solves") == 1

"""Sweep jobs as submitit callables, and launching them locally (at most N at once) or on SLURM.

A job decides its command when it starts, not when it is submitted: it resumes from the cell's last checkpoint if
there is one. So a SLURM job requeued after a time-out (submitit's Checkpointable), a job rerun by a second sweep
invocation, or one started after a machine was lost all continue from the same place.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import submitit

from lerobot_gcvrl.sweep.grid import (CONFIG_DIR, REPO_ROOT, Cell, cell_state, cells_running_here, clear_marker,
                                      last_checkpoint, launch_lock, running_marker, train_command, uses_vip,
                                      vip_command, vip_dir, vip_ready, write_marker)

log = logging.getLogger(__name__)
# One intra-op thread per job: jobs run one per core (MoDem's CPU setting, and measured fastest on 2 cores).
JOB_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "HF_HUB_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}


def prune_buffers(run_dir: Path) -> int:
    """Once a job has stopped: delete the online buffer of every checkpoint but the newest (the loop keeps
    online.keep_buffers = 2 while it runs, one spare in case the newest is damaged); their weights stay, and each
    pruned checkpoint says so (online/checkpoint.py). Returns the bytes freed."""
    # lazy: online.checkpoint imports LeRobot's train utils (~1.5 s), which only a finished job needs
    from lerobot_gcvrl.online.checkpoint import BUFFER_FILE, prune_old_buffers

    ckpts = Path(run_dir) / "checkpoints"
    if not (ckpts / "last").exists():
        return 0
    sizes = {p: p.stat().st_size for p in ckpts.glob(f"[0-9]*/training_state/{BUFFER_FILE}")}
    pruned = prune_old_buffers(ckpts, keep=1)
    return sum(size for p, size in sizes.items() if p.parent.parent in pruned)


def lower_session_priority(nice: int, autogroup: Path = Path("/proc/self/autogroup")) -> bool:
    """Give this process's whole session (Linux autogroup) the nice value `nice`; True if it took.

    With autogroup scheduling on (the default on desktop and many cloud kernels), `nice` only orders processes
    inside one session: a niced sweep started with setsid still takes an equal share of the CPU against an
    interactive session's work. Raising the session's own nice makes the sweep yield to everything else, as
    --nice promises. A no-op where autogroups do not exist."""
    try:
        autogroup.write_text(str(int(nice)))
    except OSError:
        return False
    return True


def _run_logged(cmd: list[str], log_file: Path, nice: int) -> None:
    log_file.parent.mkdir(parents=True, exist_ok=True)
    if nice:
        lower_session_priority(nice)
        cmd = ["nice", "-n", str(nice), *cmd]
    with open(log_file, "a") as f:
        f.write(f"\n$ {' '.join(cmd)}\n")
        f.flush()
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=REPO_ROOT,
                            env={**os.environ, **JOB_ENV}).returncode
    if rc != 0:
        tail = log_file.read_text(errors="replace").strip().splitlines()[-1:] or [""]
        raise RuntimeError(f"exited with {rc} ({tail[0][:300]}); full log: {log_file}")


@dataclass
class TrainJob(submitit.helpers.Checkpointable):
    """One Fig. 3 cell: train (or resume) until the cell's budget is reached."""

    cell: Cell
    root: Path
    scale: str = "cpu"
    agent_steps: int | None = None
    overrides: tuple[str, ...] = ()
    nice: int = 0
    config_dir: Path = CONFIG_DIR
    save_every_min: float | None = None  # wall-clock checkpoints on top of the config's step ones

    def cell_needs_vip_wait(self) -> bool:
        """A fresh VIP cell cannot start before its task's VIP weights exist (a resumed one has them already)."""
        return (last_checkpoint(self.cell.run_dir(self.root)) is None and uses_vip(self.cell, self.scale, self.config_dir)
                and not vip_ready(self.root, self.cell.task))

    def command(self) -> list[str]:
        return train_command(self.cell, self.root, self.scale, self.agent_steps, self.overrides, self.config_dir,
                             self.save_every_min)

    def __call__(self) -> str:
        run_dir = self.cell.run_dir(self.root)
        if running_marker(run_dir) is not None:
            return f"{self.cell.name}: already running elsewhere, skipped"
        if cell_state(self.cell, self.root, self.scale, self.agent_steps, self.config_dir).status == "done":
            return f"{self.cell.name}: done"
        if last_checkpoint(run_dir) is None and run_dir.exists():
            # Started before but killed before its first checkpoint: nothing to resume; keep its logs aside.
            stale = run_dir.with_name(f"{run_dir.name}.stale-{time.strftime('%Y%m%d-%H%M%S')}")
            shutil.move(str(run_dir), stale)
            log.warning("%s had no checkpoint; moved to %s and starting fresh", self.cell.name, stale)
        write_marker(run_dir, job=os.environ.get("SUBMITIT_JOB_ID") or os.environ.get("SLURM_JOB_ID"))
        try:
            _run_logged(self.command(), Path(self.root) / "logs" / f"{self.cell.name.replace('/', '_')}.log",
                        self.nice)
        finally:
            clear_marker(run_dir)
            prune_buffers(run_dir)
        return f"{self.cell.name}: done"


@dataclass
class VIPJob(submitit.helpers.Checkpointable):
    """The in-domain VIP weights a task's VIP configurations need (trained once per sweep root)."""

    task: str
    root: Path
    dataset: dict  # the demo dataset the task's config files name (grid.task_datasets)
    nice: int = 0

    def command(self) -> list[str]:
        return vip_command(self.task, self.root, self.dataset)

    def __call__(self) -> str:
        if not vip_ready(self.root, self.task):
            out = vip_dir(self.root, self.task)
            _run_logged(self.command(), Path(self.root) / "logs" / f"vip_{self.task}.log", self.nice)
            if not vip_ready(self.root, self.task):
                raise RuntimeError(f"VIP training for {self.task} finished without weights in {out}")
        return f"vip/{self.task}: ready"


@dataclass
class SlurmOptions:
    partition: str | None = None
    gpus_per_node: int = 1
    cpus_per_task: int = 8
    time_min: int = 24 * 60
    mem_gb: int = 64
    account: str | None = None
    extra: dict = field(default_factory=dict)


def make_executor(cluster: str, folder: Path, slurm: SlurmOptions | None = None, max_parallel: int = 2):
    """submitit's executor for `local` (processes on this machine) or `slurm`."""
    folder = Path(folder)
    if cluster == "local":
        ex = submitit.LocalExecutor(folder=folder)
        ex.update_parameters(timeout_min=7 * 24 * 60)  # no wall-clock limit of our own: jobs resume anyway
        return ex
    if cluster == "slurm":
        s = slurm or SlurmOptions()
        ex = submitit.SlurmExecutor(folder=folder, max_num_timeout=100)  # requeue on time-out, resuming each time
        params = dict(job_name="lerobot-gcvrl-sweep", time=s.time_min, gpus_per_node=s.gpus_per_node, cpus_per_task=s.cpus_per_task,
                      mem=f"{s.mem_gb}GB", array_parallelism=max_parallel, signal_delay_s=120)
        if s.partition:
            params["partition"] = s.partition
        if s.account:
            params["account"] = s.account
        if s.extra:
            params["additional_parameters"] = dict(s.extra)
        ex.update_parameters(**params)
        return ex
    raise ValueError(f"Unknown cluster {cluster!r}; choose local or slurm.")


def run_local(jobs: list, executor, max_parallel: int, poll_s: float = 5.0, on_finish=None,
              skip_reason=None, root: Path | None = None) -> list[str]:
    """Submit `jobs` through submitit's local executor keeping at most max_parallel alive; VIP jobs come first and
    a TrainJob waits until its task's VIP weights exist. With `root`, cells that another sweep command runs on this
    host under that root count against max_parallel too (jobs wait for them to end rather than share the cores).
    `skip_reason(job)` (optional), asked when a TrainJob is about to start, returns why it should not start (e.g. it
    cannot finish before a deadline) or None. Returns one line per job."""
    pending, active, results = list(jobs), [], []
    told_waiting = False
    while pending or active:
        # The lock spans count-and-start so that two sweep commands on one root never both take the last core.
        with launch_lock(root) if root is not None and pending else nullcontext():
            free, elsewhere = _free_slots(active, max_parallel, root)
            if elsewhere and pending and free <= 0 and not told_waiting:
                print(f"{elsewhere} cell(s) already running under {root} from another sweep command: waiting for "
                      f"them (--max-parallel {max_parallel} counts them)", flush=True)
                told_waiting = True
            started = _start_what_fits(pending, active, results, executor, free, skip_reason)
            if root is not None:
                _wait_for_markers(started)
        time.sleep(poll_s if active or pending else 0)
        _collect_finished(active, results, on_finish)
    return results


def _free_slots(active: list, max_parallel: int, root: Path | None) -> tuple[int, int]:
    """(jobs that may start now, cells another sweep command runs under `root` on this host)."""
    ours = {item.cell.run_dir(item.root) for item, _ in active if isinstance(item, TrainJob)}
    elsewhere = len(cells_running_here(root) - ours) if root is not None else 0
    return max_parallel - len(active) - elsewhere, elsewhere


def _start_what_fits(pending: list, active: list, results: list, executor, free: int, skip_reason) -> list:
    """Submit pending jobs in order into at most `free` slots; a TrainJob whose VIP weights are not there yet waits
    while a VIP job is pending or running, and is skipped when none is. Returns the (job, handle) pairs started."""
    started = []
    for item in list(pending):
        if len(started) >= free:
            break
        reason = skip_reason(item) if skip_reason is not None and isinstance(item, TrainJob) else None
        if reason:
            pending.remove(item)
            results.append(f"{item.cell.name}: skipped, {reason}")
            continue
        if isinstance(item, TrainJob) and item.cell_needs_vip_wait():
            vip_coming = any(isinstance(j, VIPJob) for j, _ in active) or any(isinstance(p, VIPJob) for p in pending)
            if not vip_coming:
                pending.remove(item)
                results.append(f"{item.cell.name}: skipped, no VIP weights for {item.cell.task}")
            continue
        pending.remove(item)
        active.append((item, executor.submit(item)))
        started.append(active[-1])
    return started


def _collect_finished(active: list, results: list, on_finish) -> None:
    """Move ended jobs out of `active`, one result line each; a failed cell is reported, never raised."""
    for pair in list(active):
        item, job = pair
        if not job.done():
            continue
        active.remove(pair)
        try:
            results.append(job.result())
        except Exception as e:  # one failed cell must not stop the others
            lines = [ln for ln in str(e).splitlines() if "exited with" in ln] or str(e).splitlines()[-1:]
            name = item.cell.name if isinstance(item, TrainJob) else f"vip/{item.task}"
            results.append(f"FAILED {name}: {lines[0].strip()[:400]}")
        if on_finish is not None:
            on_finish(item)


def _wait_for_markers(started: list, timeout_s: float = 120.0) -> None:
    """Until each just-submitted cell's job has written its running marker (or ended, e.g. skipped as done), so that
    another sweep command counting the cells running here sees it."""
    deadline = time.monotonic() + timeout_s
    for item, job in started:
        if not isinstance(item, TrainJob):
            continue
        while running_marker(item.cell.run_dir(item.root)) is None and not job.done() and time.monotonic() < deadline:
            time.sleep(0.1)


def submit_slurm(jobs: list, executor) -> list:
    """VIP jobs first; every cell as one job of an array (at most array_parallelism running), each requeued on
    time-out. Cells whose VIP weights are still being trained depend on that job (afterok)."""
    vip_jobs = {j.task: executor.submit(j) for j in jobs if isinstance(j, VIPJob)}
    submitted = list(vip_jobs.values())
    train_jobs = [j for j in jobs if isinstance(j, TrainJob)]
    by_dep: dict[str | None, list[TrainJob]] = {}
    for j in train_jobs:
        dep = vip_jobs.get(j.cell.task)
        by_dep.setdefault(dep.job_id if dep is not None and j.cell_needs_vip_wait() else None, []).append(j)
    base_extra = dict(executor.parameters.get("additional_parameters") or {})
    for dep, group in by_dep.items():
        extra = dict(base_extra, **({"dependency": f"afterok:{dep}"} if dep else {}))
        executor.update_parameters(additional_parameters=extra)
        with executor.batch():
            batch = [executor.submit(j) for j in group]
        submitted += batch
    return submitted

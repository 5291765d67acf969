"""The Fig. 3 grid: tasks x configurations x seeds, each cell one `lerobot-gcvrl-train` run under a sweep root.

    <root>/runs/<task>/<config>/seed_<n>/   the run's output_dir (logs, checkpoints, summary.json)
    <root>/vip/<task>/                      in-domain VIP weights the VIP configurations read
    <root>/submitit/                        submitit's job folders (pickles, stdout/stderr)

A cell's state is read from its folder alone, so any number of sweep invocations (or a new checkout) agree on
what is finished, what can resume and what must start.
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
import socket
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from lerobot_gcvrl.configurations import CONFIGURATIONS, DIAGNOSTIC_CONFIGS, FIG3
from lerobot_gcvrl.task_table import TASK_TABLE
from lerobot_gcvrl.errors import GridError
from lerobot_gcvrl.machine import same_cpu

TASKS = tuple(TASK_TABLE)  # door, hammer, pen
CONFIGS = tuple(FIG3)  # a_sparse .. e_vip_only
LABELS = {name: c.label for name, c in CONFIGURATIONS.items()}
# Not Fig. 3's: diagnostic cells run by the same engine (the ceiling, configs/<task>/oracle_d_cpu.json).
DIAGNOSTICS = tuple(DIAGNOSTIC_CONFIGS)
ALL_CONFIGS = CONFIGS + DIAGNOSTICS
SCALES = {"cpu": "_cpu", "paper": ""}  # configs/<task>/<config><suffix>.json
DEFAULT_ROOT = Path(os.environ.get("LEROBOT_GCVRL_SWEEP_ROOT", Path.home() / "lerobot_gcvrl_sweeps"))
REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO_ROOT / "configs"  # configs/<task>/<config><suffix>.json
MARKER = ".job.json"  # .seed_<n>.job.json beside a run's folder while a job runs it: pid + host


@dataclass(frozen=True)
class Cell:
    task: str
    config: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.task}/{self.config}/seed_{self.seed}"

    def run_dir(self, root: Path) -> Path:
        return Path(root) / "runs" / self.task / self.config / f"seed_{self.seed}"


def make_grid(tasks, configs, seeds) -> list[Cell]:
    for t in tasks:
        if t not in TASKS:
            raise ValueError(f"Unknown task {t!r}; choose from {list(TASKS)}.")
    for c in configs:
        if c not in ALL_CONFIGS:
            raise ValueError(f"Unknown configuration {c!r}; choose from {list(ALL_CONFIGS)}.")
    return [Cell(t, c, int(s)) for t in tasks for c in configs for s in seeds]


def config_file(cell: Cell, scale: str, config_dir: Path = CONFIG_DIR) -> Path:
    if scale not in SCALES:
        raise ValueError(f"Unknown scale {scale!r}; choose from {list(SCALES)}.")
    path = Path(config_dir) / cell.task / f"{cell.config}{SCALES[scale]}.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found (configs/make_configs.py writes the configuration files).")
    return path


def read_config(cell: Cell, scale: str, config_dir: Path = CONFIG_DIR) -> dict:
    return json.loads(config_file(cell, scale, config_dir).read_text())


def uses_vip(cell: Cell, scale: str, config_dir: Path = CONFIG_DIR) -> bool:
    return bool(read_config(cell, scale, config_dir)["online"].get("use_vip_reward", True))


def vip_dir(root: Path, task: str) -> Path:
    return Path(root) / "vip" / task


def vip_ready(root: Path, task: str) -> bool:
    d = vip_dir(root, task)
    return (d / "model.safetensors").is_file() or (d / "ensemble.json").is_file()


# ---------------------------------------------------------------------------------------------- state of a cell
def last_checkpoint(run_dir: Path) -> Path | None:
    """checkpoints/last/pretrained_model if a complete checkpoint exists (written atomically by the loop)."""
    cfg = Path(run_dir) / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    return cfg.parent if cfg.is_file() else None


def checkpoint_step(run_dir: Path) -> int | None:
    ckpt = last_checkpoint(run_dir)
    if ckpt is None:
        return None
    state = ckpt.parent / "training_state" / "training_step.json"
    try:
        return int(json.loads(state.read_text())["step"])
    except (OSError, KeyError, ValueError):
        return None


def _pid_alive(pid: int) -> bool:
    """True for a live process; a zombie (killed, not yet reaped: common in containers) counts as dead."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def marker_path(run_dir: Path) -> Path:
    """Beside the run's folder, not in it: lerobot-train refuses to start fresh in an existing output_dir."""
    return Path(run_dir).parent / f".{Path(run_dir).name}{MARKER}"


def running_marker(run_dir: Path) -> dict | None:
    """The marker of a job running now on this host (a stale marker of a killed job is ignored)."""
    path = marker_path(run_dir)
    try:
        marker = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if marker.get("host") == socket.gethostname() and not _pid_alive(int(marker.get("pid", -1))):
        return None
    return marker


def cells_running_here(root: Path) -> set[Path]:
    """Run folders under `root` that a live job on this host runs now, whichever sweep command started it: what a
    second `run` on the same root must count against --max-parallel, since those jobs hold this machine's cores."""
    running = set()
    for path in (Path(root) / "runs").glob(f"*/*/.seed_*{MARKER}"):
        run_dir = path.with_name(path.name.removeprefix(".").removesuffix(MARKER))
        marker = running_marker(run_dir)
        if marker is not None and marker.get("host") == socket.gethostname():
            running.add(run_dir)
    return running


@contextmanager
def launch_lock(root: Path):
    """Held by a sweep command while it counts the cells running on this host and starts its next ones, until they
    have written their markers: two commands on one root would otherwise both see the same free core in the seconds
    between a job's submission and its marker."""
    path = Path(root) / ".launch.lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def write_marker(run_dir: Path, **extra) -> Path:
    path = marker_path(run_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp")
    tmp.write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname(), **extra}))
    tmp.replace(path)
    return path


def clear_marker(run_dir: Path) -> None:
    marker_path(run_dir).unlink(missing_ok=True)


def _last_row(path: Path, phase: str | None) -> dict | None:
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if phase is None or r.get("phase") == phase]
    return rows[-1] if rows else None


def last_eval(run_dir: Path) -> dict | None:
    """The last online-phase row of a run's eval_log.csv."""
    return _last_row(Path(run_dir) / "eval_log.csv", "step")


def _eval_fields(row: dict | None) -> dict:
    return dict(last_eval_step=int(row["step"]) if row else None,
                last_success=float(row["success_rate"]) if row else None)


@dataclass
class CellState:
    status: str  # done | running | resumable | new
    step: int | None  # last checkpoint's agent step
    target: int
    last_eval_step: int | None = None
    last_success: float | None = None
    source: str | None = None  # a gathered results folder, when the cell finished on another machine
    live_step: int | None = None  # a running job's latest logged agent step (ahead of its checkpoint)


def target_steps(cell: Cell, scale: str, agent_steps: int | None, config_dir: Path = CONFIG_DIR) -> int:
    return int(agent_steps or read_config(cell, scale, config_dir)["online"]["agent_steps"])


def gathered_state(cell: Cell, results: Path | None, target: int) -> CellState | None:
    """The cell as finished in a gathered results folder (results/fig3/<task>/<config>/seed_<n>.json + .csv), if it
    reached `target` there. Sweep roots live outside the checkout and do not survive a new machine; the committed
    results of finished cells do, so a rerun on a fresh machine skips them instead of paying for them again."""
    if results is None:
        return None
    info_path = Path(results) / cell.task / cell.config / f"seed_{cell.seed}.json"
    try:
        info = json.loads(info_path.read_text())
    except (OSError, ValueError):
        return None
    step = info.get("checkpoint_step")
    if info.get("status") != "done" or step is None or int(step) < target:
        return None
    ev = _last_row(info_path.with_suffix(".csv"), phase=None)  # gathered CSVs hold the online phase only
    return CellState("done", int(step), target, **_eval_fields(ev), source=str(info_path.parent))


def cell_state(cell: Cell, root: Path, scale: str, agent_steps: int | None = None,
               config_dir: Path = CONFIG_DIR, results: Path | None = None) -> CellState:
    """done | running | resumable | new, from the cell's run folder; a cell that never started under this root but
    finished in `results` (the gathered, committed eval logs) is done. A checkpoint at the budget is done even while
    another command's job extends the run past it (the job still counts against --max-parallel: its marker)."""
    run_dir = cell.run_dir(root)
    target = target_steps(cell, scale, agent_steps, config_dir)
    step = checkpoint_step(run_dir)
    if step is None and running_marker(run_dir) is None:
        finished = gathered_state(cell, results, target)
        if finished is not None:
            return finished
    extra = _eval_fields(last_eval(run_dir))
    if step is not None and step >= target:  # also while a job resumes it toward a longer budget (`--agent-steps`)
        return CellState("done", step, target, **extra)
    if running_marker(run_dir) is not None:
        return CellState("running", step, target, live_step=logged_step(run_dir), **extra)
    if step is not None:
        return CellState("resumable", step, target, **extra)
    return CellState("new", None, target, **extra)


def logged_step(run_dir: Path) -> int | None:
    """The agent step of the last episode in the run's train_log.csv (None before the first episode ends)."""
    path = Path(run_dir) / "train_log.csv"
    try:
        with open(path, newline="") as f:
            last = None
            for last in csv.DictReader(f):
                pass
        return int(last["step"]) if last else None
    except (OSError, KeyError, ValueError, TypeError):
        return None


# ---------------------------------------------------------------------------------------------- time to finish
def recent_rate(run_dir: Path, rows: int = 20) -> float | None:
    """Agent steps per second over a run's last `rows` episodes (its train_log.csv; wall_s carries over resumes)."""
    path = Path(run_dir) / "train_log.csv"
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        log_rows = [r for r in csv.DictReader(f) if r.get("phase") != "seed"][-rows:]
    if len(log_rows) < 2:
        return None
    steps = int(log_rows[-1]["step"]) - int(log_rows[0]["step"])
    wall = float(log_rows[-1]["wall_s"]) - float(log_rows[0]["wall_s"])
    return steps / wall if steps > 0 and wall > 0 else None


def finished_rate(cell: Cell, root: Path, results: Path | None = None) -> float | None:
    """Mean agent steps/s of finished runs of the same task and configuration (this root's summaries, then the
    gathered results' state files of runs on this kind of CPU): the estimate for a cell that has not run yet. Rates
    measured on another CPU do not count (the same config ran 2.8x slower on an AVX2 EPYC than on an AMX Xeon, and
    about 1.5x slower than on an AVX-512 EPYC of the same model name)."""
    rates = []
    for summary in (Path(root) / "runs" / cell.task / cell.config).glob("seed_*/summary.json"):
        rates.append(json.loads(summary.read_text()).get("agent_steps_per_s"))
    if results is not None:
        for info in (Path(results) / cell.task / cell.config).glob("seed_*.json"):
            info = json.loads(info.read_text())
            if same_cpu(info.get("machine")):
                rates.append(info.get("agent_steps_per_s"))
    rates = [float(r) for r in rates if r]
    return sum(rates) / len(rates) if rates else None


def machine_rate(root: Path) -> float | None:
    """Mean agent steps/s of every run under this root: what this machine does now, for a cell none of whose
    siblings has run here. A finished run counts with its whole-run rate (BC, evals and start-up included: a new cell
    pays them too; its last episodes alone ran ~1.4x faster than that on door), a running one with its recent rate."""
    rates = []
    for d in sorted((Path(root) / "runs").glob("*/*/seed_*")):
        summary = d / "summary.json"
        rate = json.loads(summary.read_text()).get("agent_steps_per_s") if summary.is_file() else recent_rate(d)
        if rate:
            rates.append(float(rate))
    return sum(rates) / len(rates) if rates else None


def seconds_to_finish(cell: Cell, state: CellState, root: Path, results: Path | None = None) -> float | None:
    """Estimated seconds until the cell reaches its budget at the rate it (or its finished siblings, or the runs
    of this root) ran; None when nothing has been measured yet."""
    rate = recent_rate(cell.run_dir(root)) or finished_rate(cell, root, results) or machine_rate(root)
    if rate is None:
        return None
    return max(state.target - (state.step or 0), 0) / rate


# ---------------------------------------------------------------------------------------------- commands
def train_command(cell: Cell, root: Path, scale: str, agent_steps: int | None = None,
                  overrides: tuple[str, ...] = (), config_dir: Path = CONFIG_DIR,
                  save_every_min: float | None = None) -> list[str]:
    """The lerobot-gcvrl-train command for this cell now: resume from the last checkpoint (with its buffer) if there
    is one, else a fresh start from configs/. `overrides` ("online.eval_episodes=5") apply to fresh starts only; a
    resumed run keeps its stored config except the budget and the wall-clock checkpoint cadence."""
    run_dir = cell.run_dir(root)
    cmd = [sys.executable, "-m", "lerobot_gcvrl.scripts.train"]
    ckpt = last_checkpoint(run_dir)
    if ckpt is not None:
        cmd += [f"--config_path={ckpt / 'train_config.json'}", "--resume=true"]
    else:
        cmd += [f"--config_path={config_file(cell, scale, config_dir)}", f"--seed={cell.seed}",
                f"--output_dir={run_dir}", f"--job_name={cell.task}_{cell.config}_s{cell.seed}"]
        if uses_vip(cell, scale, config_dir):
            cmd.append(f"--online.vip_path={vip_dir(root, cell.task)}")
        cmd += [f"--{o}" for o in overrides]
    if agent_steps is not None:
        cmd.append(f"--online.agent_steps={agent_steps}")
    if save_every_min is not None:  # fresh and resumed runs alike: how often to checkpoint is not a method setting
        cmd.append(f"--online.save_every_min={save_every_min:g}")
    return cmd


def task_datasets(cells: list[Cell], scale: str, config_dir: Path = CONFIG_DIR) -> dict[str, dict]:
    """task -> the demo dataset ({"repo_id", "root"}) its cells' config files name, the one its VIP weights train
    on. A sweep root holds one set of VIP weights per task, so a grid whose cells of one task name different demo
    datasets is refused: their VIP cells would read weights trained on another demo set."""
    named: dict[str, dict[str, list[str]]] = {}
    for cell in cells:
        ds = read_config(cell, scale, config_dir).get("dataset") or {}
        key = json.dumps({"repo_id": ds.get("repo_id"), "root": ds.get("root")})
        named.setdefault(cell.task, {}).setdefault(key, []).append(cell.config)
    for task, sets in named.items():
        if len(sets) > 1:
            listing = "; ".join(f"{', '.join(dict.fromkeys(configs))}: {key}" for key, configs in sets.items())
            raise GridError(f"The {task} cells name different demo datasets in {Path(config_dir)} ({listing}). "
                            f"All configurations of a task must name one (its VIP weights are trained once, on it): "
                            f"give every {task} config file the same \"dataset\".")
    return {task: json.loads(next(iter(sets))) for task, sets in named.items()}


def vip_command(task: str, root: Path, dataset: dict, repo: Path = REPO_ROOT) -> list[str]:
    """In-domain VIP weights for a task, with the recipe `make demo` uses (all 5 demos, goal frames appended, door
    also state-interpolated episodes), on the demo dataset the task's config files name (`task_datasets`); a
    relative dataset root is the checkout's, as in lerobot-gcvrl-train."""
    if not dataset.get("root") or not dataset.get("repo_id"):
        raise GridError(f"The {task} config files name no local demo dataset (dataset.root and dataset.repo_id): "
                        f"got {dataset}; VIP weights are trained on its demos.")
    cmd = [sys.executable, "-m", "lerobot_gcvrl.scripts.train_vip",
           "--dataset", str(Path(repo) / dataset["root"]),
           "--repo-id", dataset["repo_id"], "--append-goal", "5", "--steps", "250",
           "--output-dir", str(vip_dir(root, task))]
    if task == "door":
        cmd += ["--synthetic-door", "16"]
    return cmd

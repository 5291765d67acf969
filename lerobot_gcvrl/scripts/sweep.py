"""`lerobot-gcvrl-sweep`: the Fig. 3 grid (tasks x configurations x seeds) of lerobot-gcvrl-train jobs via submitit.

    # the CPU-scale grid on this machine, two jobs at a time (one core each), nice'd
    lerobot-gcvrl-sweep run --tasks door hammer pen --seeds 1 2 --cluster local --max-parallel 2 --nice 10
    # the same grid at paper scale on SLURM (one GPU per job, requeued on time-out, resuming each time)
    lerobot-gcvrl-sweep run --scale paper --seeds 1 2 3 4 --cluster slurm --partition gpu --gpus 1 --time-min 1440
    lerobot-gcvrl-sweep run ... --dry-run         # print the jobs, their commands and time to finish, start nothing
    lerobot-gcvrl-sweep run ... --deadline-min 150  # start only cells estimated to finish within 150 min
    lerobot-gcvrl-sweep status                     # every cell: state, checkpoint step, last eval; work left
    lerobot-gcvrl-sweep gather --out results/fig3  # eval logs -> results/fig3/<task>/<config>/seed_<n>.csv, figure, table
    lerobot-gcvrl-sweep floor --episodes 100       # what the zero action scores on the eval seeds: floor.json

Rerunning the same `run` command is safe: finished cells are skipped, running ones left alone, interrupted ones
resume from their last checkpoint (buffer included), before any new cell starts; new cells start in the order of
--tasks x --configs x --seeds; --max-parallel also counts cells that another `run` on the same root runs on this
host. Runs live under --root (default ~/lerobot_gcvrl_sweeps/<name>,
or $LEROBOT_GCVRL_SWEEP_ROOT), outside the checkout.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from lerobot_gcvrl.sweep.floor import floor_on_eval_seeds, floor_overall, load_floor, measure_floor, write_floor
from lerobot_gcvrl.sweep.gather import FIG3_SMOOTH, gather, load_results, plot_fig3, write_table
from lerobot_gcvrl.sweep.grid import (ALL_CONFIGS, CONFIG_DIR, CONFIGS, DEFAULT_ROOT, REPO_ROOT, TASKS, Cell,
                                      cell_state, make_grid, seconds_to_finish, target_steps, task_datasets, uses_vip,
                                      vip_ready)
from lerobot_gcvrl.sweep.jobs import SlurmOptions, TrainJob, VIPJob, make_executor, run_local, submit_slurm


TABLE_HEADER = """# Fig. 3 at {scale} scale

Written by `lerobot-gcvrl-sweep gather` from the eval logs in this folder (`<task>/<config>/seed_<n>.csv`, one row
per eval of held-out episodes; `seed_<n>.json` says whether the run finished). Figure: `fig3.png`."""


def _grid_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--root", type=Path, default=None, help=f"sweep root (default {DEFAULT_ROOT}/<name>)")
    p.add_argument("--name", default="fig3_cpu", help="sweep name, the root's last folder (default fig3_cpu)")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    p.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=ALL_CONFIGS)
    p.add_argument("--seeds", nargs="+", type=int, default=[1, 2])
    p.add_argument("--scale", choices=("cpu", "paper"), default="cpu",
                   help="configs/<task>/<config>_cpu.json (default) or the paper-scale <config>.json")
    p.add_argument("--agent-steps", type=int, default=None, help="budget per run (default: the config's)")
    p.add_argument("--config-dir", type=Path, default=CONFIG_DIR,
                   help="folder of <task>/<config>[_cpu].json files (default: the repo's configs/)")
    p.add_argument("--results", type=Path, default=None,
                   help="gathered results whose finished cells count as done, so a fresh machine does not rerun "
                        "them (default: the repo's results/fig3 for its own CPU configs; 'none' to ignore)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="lerobot-gcvrl-sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="launch (or resume) every unfinished cell")
    _grid_args(run)
    run.add_argument("--cluster", choices=("local", "slurm"), default="local")
    run.add_argument("--max-parallel", type=int, default=2, help="jobs at once (local) / array parallelism (slurm)")
    run.add_argument("--nice", type=int, default=10, help="local jobs' niceness (0 = none)")
    run.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                     help="extra lerobot-gcvrl-train setting for fresh starts, e.g. online.eval_episodes=5")
    run.add_argument("--dry-run", action="store_true", help="print the jobs and their commands, start nothing")
    run.add_argument("--save-every-min", type=float, default=10.0,
                     help="jobs also checkpoint this often (wall-clock minutes; 0 = the config's step cadence only), "
                          "so a killed job loses at most about this much on any machine (default 10)")
    run.add_argument("--gather-to", type=Path, default=None,
                     help="local: gather results into this folder each time a job ends (e.g. results/fig3)")
    run.add_argument("--deadline-min", type=float, default=None,
                     help="local: start a cell only if it is estimated to finish within this many minutes from now "
                          "(its own recent agent steps/s, else its finished siblings'; unmeasured cells start). For "
                          "machines that do not outlive a session: a cell cut off there is lost with its buffer")
    run.add_argument("--partition", default=None)
    run.add_argument("--gpus", type=int, default=1, help="GPUs per SLURM job")
    run.add_argument("--cpus", type=int, default=8, help="CPUs per SLURM job")
    run.add_argument("--mem-gb", type=int, default=64)
    run.add_argument("--time-min", type=int, default=24 * 60, help="SLURM time limit per job (requeued after)")
    run.add_argument("--account", default=None)
    status = sub.add_parser("status", help="list every cell with its state, step and last eval, and the work left")
    _grid_args(status)
    status.add_argument("--max-parallel", type=int, default=2, help="jobs at once, for the time-left estimate")
    g = sub.add_parser("gather", help="copy eval logs into --out, draw Fig. 3 and write its table")
    _grid_args(g)
    g.add_argument("--out", type=Path, default=Path("results/fig3"))
    g.add_argument("--smooth", type=int, default=FIG3_SMOOTH,
                   help="figure: each seed's trailing mean over this many evals (default 3, the evals the table's "
                        "'at end' pools at the CPU scale; 1 = raw)")
    fl = sub.add_parser("floor", help="measure what the zero action scores on the runs' eval seeds (floor.json); "
                                      "gather draws and tables it")
    fl.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    fl.add_argument("--scale", choices=("cpu", "paper"), default="cpu")
    fl.add_argument("--config-dir", type=Path, default=CONFIG_DIR)
    fl.add_argument("--episodes", type=int, default=None,
                    help="seeds from the runs' first eval seed (default: their eval_episodes, i.e. the very episodes "
                         "every eval runs; more give the rate over more seeds)")
    fl.add_argument("--eval-episodes", type=int, default=None,
                    help="the runs' episodes per eval where the grid overrides its configs' (e.g. "
                         "--override online.eval_episodes=20); default: the configs'")
    fl.add_argument("--out", type=Path, default=Path("results/fig3"))
    return p


def _root(args) -> Path:
    return (args.root or DEFAULT_ROOT / args.name).expanduser().resolve()


def _results_dir(args) -> Path | None:
    if args.results is None:  # the committed CPU results belong to the repo's own CPU configs only
        repo_configs = Path(args.config_dir).resolve() == CONFIG_DIR.resolve()
        return REPO_ROOT / "results" / "fig3" if args.scale == "cpu" and repo_configs else None
    return None if str(args.results).lower() == "none" else args.results


def _states(args, root):
    cells = make_grid(args.tasks, args.configs, args.seeds)
    results = _results_dir(args)
    return cells, {c: cell_state(c, root, args.scale, args.agent_steps, args.config_dir, results) for c in cells}


def cmd_status(args) -> int:
    root = _root(args)
    cells, states = _states(args, root)
    print(f"sweep root: {root}")
    print(f"{'cell':<28} {'state':<10} {'checkpoint':>12} {'last eval':>18} {'now at':>8}")
    for c in cells:
        s = states[c]
        ck = f"{s.step or 0}/{s.target}"
        ev = "–" if s.last_eval_step is None else f"{s.last_success:.0%} @ {s.last_eval_step}"
        where = f"  (finished earlier: {s.source})" if s.source else ""
        now = "" if s.live_step is None else str(s.live_step)
        print(f"{c.name:<28} {s.status:<10} {ck:>12} {ev:>18} {now:>8}{where}")
    counts = {k: sum(s.status == k for s in states.values()) for k in ("done", "running", "resumable", "new")}
    print("  ".join(f"{k}: {v}" for k, v in counts.items()))
    left = [c for c in cells if states[c].status != "done"]
    if left:
        results = _results_dir(args)
        etas = [seconds_to_finish(c, states[c], root, results) for c in left]
        known = [e for e in etas if e is not None]
        hours = sum(known) / 3600
        unknown = f" ({len(etas) - len(known)} without a measured rate not counted)" if len(known) < len(etas) else ""
        print(f"left: {len(left)} cells, ~{hours:.1f} core-hours at the rates measured on this CPU{unknown}; "
              f"~{hours / max(args.max_parallel, 1):.1f} h with {args.max_parallel} at once (--max-parallel)")
    return 0


def cmd_run(args) -> int:
    root = _root(args)
    cells, states = _states(args, root)
    # Interrupted cells first (their progress and buffers are on disk), then new ones, each in the grid's order: the
    # order of --tasks, --configs and --seeds is the order cells start in.
    todo = [c for c in cells if states[c].status == "resumable"] + [c for c in cells if states[c].status == "new"]
    overrides = tuple(o.removeprefix("--") for o in args.override)
    datasets = task_datasets(cells, args.scale, args.config_dir)  # one demo set per task, before anything starts
    jobs = [VIPJob(t, root, datasets[t], args.nice) for t in dict.fromkeys(c.task for c in todo)
            if not vip_ready(root, t) and any(uses_vip(c, args.scale, args.config_dir) and states[c].status == "new"
                                              for c in todo if c.task == t)]
    jobs += [TrainJob(c, root, args.scale, args.agent_steps, overrides, args.nice, args.config_dir,
                      args.save_every_min or None) for c in todo]
    print(f"sweep root: {root}; {len(cells)} cells: " + ", ".join(
        f"{k} {sum(s.status == k for s in states.values())}" for k in ("done", "running", "resumable", "new")))
    deadline = None if args.deadline_min is None else time.time() + 60 * args.deadline_min
    results_dir = _results_dir(args)
    for j in jobs:
        if isinstance(j, VIPJob):
            print(f"  [vip {j.task}] {shlex.join(j.command())}")
        else:
            eta = seconds_to_finish(j.cell, states[j.cell], root, results_dir)
            eta_txt = "" if eta is None else f" (~{eta / 60:.0f} min to finish)"
            print(f"  [{j.cell.name} {states[j.cell].status}{eta_txt}] {shlex.join(j.command())}")
    if args.dry_run or not jobs:
        return 0
    slurm = SlurmOptions(args.partition, args.gpus, args.cpus, args.time_min, args.mem_gb, args.account)
    executor = make_executor(args.cluster, root / "submitit", slurm, args.max_parallel)
    if args.cluster == "slurm":
        for job in submit_slurm(jobs, executor):
            print(f"submitted SLURM job {job.job_id}")
        return 0

    def on_finish(_item):  # keep results/ current as cells finish
        if args.gather_to is not None:
            _gather(args, root, args.gather_to)

    def skip_reason(job: TrainJob) -> str | None:  # asked when the job would start, with the rates measured then
        if deadline is None:
            return None
        state = cell_state(job.cell, root, args.scale, args.agent_steps, args.config_dir, results_dir)
        eta = seconds_to_finish(job.cell, state, root, results_dir)
        left = deadline - time.time()
        if eta is not None and eta > left:
            return f"needs ~{eta / 60:.0f} min, {max(left, 0) / 60:.0f} min left before the deadline"
        return None

    results = run_local(jobs, executor, args.max_parallel, on_finish=on_finish, skip_reason=skip_reason, root=root)
    print("\n".join(results))
    return int(any(r.startswith("FAILED") for r in results))


def _gather(args, root: Path, out: Path | None = None) -> list[Path]:
    out = out or args.out
    cells, states = _states(args, root)
    written = gather(cells, states, root, out)
    results = load_results(out)
    # A budget for every task in the folder, also those gathered earlier by a run over other --tasks / --configs.
    known = {c.task: c for c in cells}
    known.update({t: Cell(t, config, 1) for t, config in results if t not in known})
    budgets = {t: target_steps(cell, args.scale, args.agent_steps, args.config_dir) for t, cell in known.items()}
    if results:
        floors = load_floor(out)
        smooth = getattr(args, "smooth", FIG3_SMOOTH)  # `run --gather-to` draws as `gather` does by default
        per_seed = "each seed's raw evals" if smooth == 1 else f"each seed a trailing mean over {smooth} evals"
        plot_fig3(results, out / "fig3.png", budgets=budgets, floors=floors, smooth=smooth,
                  title=f"Fig. 3 at {args.scale} scale: mean eval success (top) and dense return (bottom, measured "
                  f"only) over seeds, {per_seed}, 95 % CI (dashed: unfinished runs)")
        write_table(results, budgets, out / "README.md", header=TABLE_HEADER.format(scale=args.scale), floors=floors,
                    configs=tuple(args.configs))
    return written


def cmd_gather(args) -> int:
    if args.smooth < 1:  # before anything is copied
        raise SystemExit(f"--smooth must be at least 1 eval (1 = raw), got {args.smooth}.")
    root = _root(args)
    written = _gather(args, root)
    print(f"gathered {len(written)} eval logs from {root} into {args.out}")
    if written:
        print(f"figure: {args.out / 'fig3.png'}; table: {args.out / 'README.md'}")
    return 0


def cmd_floor(args) -> int:
    if args.episodes is not None and args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}.")
    floors = measure_floor(args.tasks, args.episodes, args.scale, args.config_dir, args.eval_episodes)
    path = write_floor(args.out, floors)
    for task, rec in floors.items():
        print(f"{task}: zero action {floor_on_eval_seeds(rec):.0f} % on the {rec['eval_episodes']} eval seeds, "
              f"{floor_overall(rec):.0f} % over {len(rec['successes'])} seeds from {rec['seed']}")
    print(f"wrote {path}; `lerobot-gcvrl-sweep gather --out {args.out}` draws and tables it")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return {"run": cmd_run, "status": cmd_status, "gather": cmd_gather, "floor": cmd_floor}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())

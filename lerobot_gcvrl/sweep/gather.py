"""Gather a sweep's eval logs into results/fig3/ and draw Fig. 3 and its table from them.

    results/fig3/<task>/<config>/seed_<n>.csv    the run's eval_log.csv (rows of the online phase)
    results/fig3/<task>/<config>/seed_<n>.json   state (finished or in progress), budget, throughput
    results/fig3/fig3.png                         one panel per task, mean success and Student-t 95 % CI over seeds;
                                                  below it the eval's dense return (the simulator's shaped reward,
                                                  logged for measurement: progress where success is still 0)
    results/fig3/README.md                        the table and the paper's five findings beside ours
    results/fig3/floor.json                       (`lerobot-gcvrl-sweep floor`) what the zero action scores on the
                                                  same eval seeds: drawn and tabled where measured
"""

from __future__ import annotations

import csv
import json
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_gcvrl.online.csv_log import write_csv
from lerobot_gcvrl.online.plots import pyplot, save_figure, style_success_axis
from lerobot_gcvrl.stats import chi2_sf, half_width95, mean_ci
from lerobot_gcvrl.sweep.floor import floor_on_eval_seeds, floor_overall
from lerobot_gcvrl.sweep.grid import ALL_CONFIGS, CONFIGS, LABELS, TASKS, Cell, CellState

# "At the end" and "at half budget" pool the evals of the last 1/WINDOW_FRACTION of the steps before the mark
# (at 20K with an eval every 1K: 18K, 19K and 20K, 30 episodes).
WINDOW_FRACTION = 10
# The figure draws each seed as a trailing mean over this many evals (at the CPU scale: the evals 'at end' pools).
FIG3_SMOOTH = 3
# Evals land on episode ends, a few agent steps past a mark: an eval up to this far past a step counts for it.
EVAL_SLACK = 200
EVAL_COLUMNS = ["step", "wall_s", "success_rate", "avg_return", "avg_dense_return", "n_episodes"]


def mark_lost(cell: Cell, root: Path, out: Path) -> bool:
    """A gathered run that was unfinished and whose folder is not under this root (a machine that went away) can no
    longer resume: its state file says "lost" (its partial eval log stays as evidence). True if it was marked."""
    info_path = Path(out) / cell.task / cell.config / f"seed_{cell.seed}.json"
    if cell.run_dir(root).exists() or not info_path.is_file():
        return False
    info = json.loads(info_path.read_text())
    if info.get("status") in ("done", "lost"):
        return False
    info.update(status="lost", lost_noticed=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    info_path.write_text(json.dumps(info, indent=2) + "\n")
    return True


def gather(cells: list[Cell], states: dict[Cell, CellState], root: Path, out: Path) -> list[Path]:
    """Copy every started cell's eval log (online phase, up to the grid's budget) and a small state file into
    out/<task>/<config>/; cells gathered earlier from a run that no longer exists and never finished are marked lost.
    Evals past the budget (a run resumed toward a longer one by another `run --agent-steps`) stay out, so a grid's
    folder holds what its budget measured and the extension gathers into its own."""
    written = []
    for cell in cells:
        src = cell.run_dir(root) / "eval_log.csv"
        if not src.is_file():
            mark_lost(cell, root, out)
            continue
        with open(src, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("phase") == "step"]
        st = states[cell]
        rows = [r for r in rows if int(float(r["step"])) <= st.target + EVAL_SLACK]
        if not rows:
            continue
        dest = Path(out) / cell.task / cell.config / f"seed_{cell.seed}.csv"
        dest.parent.mkdir(parents=True, exist_ok=True)
        write_csv(dest, rows, EVAL_COLUMNS)
        info = {"status": st.status, "checkpoint_step": st.step, "target_steps": st.target,
                "gathered": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
        summary = cell.run_dir(root) / "summary.json"
        if summary.is_file() and st.status == "done":
            s = json.loads(summary.read_text())
            info.update({k: s[k] for k in ("wall_s", "agent_steps_per_s", "peak_rss_mib", "bc_success", "machine")
                         if k in s})
        info_path = dest.with_suffix(".json")
        if _changed(info_path, info):  # unchanged cells keep their file, "gathered" time included (no git churn)
            info_path.write_text(json.dumps(info, indent=2) + "\n")
        written.append(dest)
    return written


def _changed(info_path: Path, info: dict) -> bool:
    """Does `info` say anything but the gathering time that the state file at info_path does not?"""
    if not info_path.is_file():
        return True
    try:
        old = json.loads(info_path.read_text())
    except json.JSONDecodeError:
        return True
    return {k: v for k, v in old.items() if k != "gathered"} != {k: v for k, v in info.items() if k != "gathered"}


@dataclass
class Curve:
    steps: list[int]
    success: list[float]  # 0-100
    finished: bool
    n_episodes: int = 10  # per eval
    seed: int | None = None
    dense: list[float] | None = None  # mean dense return per eval (None: not logged)
    bc_success: float | None = None  # %, the eval of the BC-pre-trained policy before the online phase (None: no BC)


def load_results(out: Path) -> dict[tuple[str, str], list[Curve]]:
    """(task, config) -> one curve per seed, from the gathered files."""
    res: dict[tuple[str, str], list[Curve]] = {}
    for csv_path in sorted(Path(out).glob("*/*/seed_*.csv")):
        task, config = csv_path.parent.parent.name, csv_path.parent.name
        with open(csv_path, newline="") as f:
            rows = list(csv.DictReader(f))
        info_path = csv_path.with_suffix(".json")
        info = json.loads(info_path.read_text()) if info_path.is_file() else {}
        n_eps = int(float(rows[0].get("n_episodes") or 10)) if rows else 10
        has_dense = bool(rows) and all(r.get("avg_dense_return") not in (None, "") for r in rows)
        bc = info.get("bc_success")
        curve = Curve([int(r["step"]) for r in rows], [100 * float(r["success_rate"]) for r in rows],
                      info.get("status") == "done", n_eps, int(csv_path.stem.removeprefix("seed_")),
                      [float(r["avg_dense_return"]) for r in rows] if has_dense else None,
                      None if bc is None else 100 * float(bc))
        res.setdefault((task, config), []).append(curve)
    return res


def value_at(curve: Curve, step: int, values: list[float] | None = None) -> float:
    """Success (or `values`, one per eval) at the last eval at or before `step` (evals land on episode ends, a few
    steps past the mark)."""
    values = curve.success if values is None else values
    pts = [s for s in curve.steps if s <= step + EVAL_SLACK]
    return values[len(pts) - 1] if pts else float("nan")


def window_mean(curve: Curve, step: int, width: int, values: list[float] | None = None) -> float:
    """Mean success (or `values`) of the evals in [step - width, step]: at 10 episodes per eval one eval is too noisy
    to read (results/fig3/stability.md: one checkpoint reads 0-30 % from repeat to repeat), the last few pooled are
    not."""
    values = curve.success if values is None else values
    vals = [v for s, v in zip(curve.steps, values) if step - width <= s <= step + EVAL_SLACK]
    return float(np.mean(vals)) if vals else value_at(curve, step, values)


def auc(curve: Curve, budget: int) -> float:
    """Area under success-vs-steps over [0, budget] divided by the budget (= mean success, in %)."""
    xs = [0, *[min(s, budget) for s in curve.steps]]
    ys = [0.0, *curve.success]
    return float(np.trapezoid(ys, xs) / budget)


@dataclass
class CellStats:
    n: int
    final: tuple[float, float]
    half: tuple[float, float]
    auc: tuple[float, float]
    finals: list[float]  # per seed
    dense_final: tuple[float, float] | None = None  # dense return at the end (None: not logged by every seed)
    bc: tuple[float, float] | None = None  # success after BC, before the online phase (None: not every seed has BC)


def cell_stats(curves: list[Curve], budget: int) -> CellStats | None:
    done = [c for c in curves if c.finished]
    if not done:
        return None
    width = budget // WINDOW_FRACTION
    finals = [window_mean(c, budget, width) for c in done]
    dense = (mean_ci([window_mean(c, budget, width, c.dense) for c in done])
             if all(c.dense is not None for c in done) else None)
    bc = mean_ci([c.bc_success for c in done]) if all(c.bc_success is not None for c in done) else None
    return CellStats(len(done), mean_ci(finals), mean_ci([window_mean(c, budget // 2, width) for c in done]),
                     mean_ci([auc(c, budget) for c in done]), finals, dense, bc)


@dataclass
class Stability:
    evals: int  # evals in the window
    mean: float  # success %, pooled over the window
    lo: float
    hi: float
    p_value: float  # dispersion test: evals as binomial draws of one success rate (small p: the policy swings)


def stability(curve: Curve, start: int) -> Stability | None:
    """Is the swing between evals from step `start` on eval noise? Under a constant success rate p each eval's
    count of successes is Binomial(n, p); the dispersion statistic sum (x_i - n p)^2 / (n p (1 - p)) is then
    ~ chi-square with k - 1 dof. A p-value well above 0.05 says the swings are what n episodes per eval give."""
    counts = [round(s / 100 * curve.n_episodes) for st, s in zip(curve.steps, curve.success) if st >= start]
    if len(counts) < 3:
        return None
    n, k = curve.n_episodes, len(counts)
    p = sum(counts) / (n * k)
    stat = 0.0 if p in (0.0, 1.0) else sum((x - n * p) ** 2 for x in counts) / (n * p * (1 - p))
    pct = [100 * x / n for x in counts]
    return Stability(k, 100 * p, min(pct), max(pct), 1.0 if p in (0.0, 1.0) else chi2_sf(stat, k - 1))


def trailing_mean(values: list[float], width: int) -> list[float]:
    """Each value replaced by the mean of itself and up to `width - 1` values before it (width 1: unchanged)."""
    if width < 1:
        raise ValueError(f"smoothing width must be >= 1 eval, got {width}.")
    return [float(np.mean(values[max(0, i - width + 1):i + 1])) for i in range(len(values))]


def _draw_cells(ax, task: str, results: dict[tuple[str, str], list[Curve]], metric: str, smooth: int = 1) -> None:
    """One curve per configuration of `task` on `ax`: the mean of `metric` ("success" or "dense") over finished seeds
    with a shaded 95 % CI; cells with only runs in progress dashed (mean over the steps all of them reached). Each
    seed's evals are first a trailing mean over `smooth` evals (10 episodes each are ~+-13 points of binomial noise at
    20 %). Success curves of BC-pre-trained cells start at step 0 with the BC policy's eval (never smoothed)."""
    colors = dict(zip(ALL_CONFIGS, ["tab:gray", "tab:blue", "tab:orange", "tab:green", "tab:red", "black"]))
    for config in ALL_CONFIGS:  # the diagnostics only where they were run
        curves = [c for c in results.get((task, config), []) if getattr(c, metric) is not None]
        done = [c for c in curves if c.finished]
        use, ls = (done, "-") if done else (curves, "--")
        if not use:
            continue
        points = [dict(zip(c.steps, trailing_mean(getattr(c, metric), smooth))) for c in use]
        if metric == "success" and all(c.bc_success is not None for c in use):
            points = [{0: c.bc_success, **p} for c, p in zip(use, points)]  # where phase 1 (BC) left the policy
        steps = sorted(set.intersection(*(set(p) for p in points)))
        if not steps:
            continue
        vals = np.array([[p[s] for s in steps] for p in points])
        mean = vals.mean(0)
        label = f"{LABELS[config]} (n={len(use)}{'' if done else ', unfinished'})"
        ax.plot(steps, mean, ls=ls, color=colors[config], label=label)
        if len(use) > 1:
            half = half_width95(vals)
            ax.fill_between(steps, mean - half, mean + half, color=colors[config], alpha=0.12, lw=0)


def plot_fig3(results: dict[tuple[str, str], list[Curve]], out_png: Path, title: str = "",
              budgets: dict[str, int] | None = None, floors: dict[str, dict] | None = None, smooth: int = 1) -> Path:
    """One panel per task, one curve per configuration: mean success over finished seeds with a shaded 95 % CI;
    cells with only runs in progress are drawn dashed. Where the eval logs have it, a second row draws the eval's
    dense return the same way: the simulator's shaped reward, logged for measurement only ((a)-(e) never train on
    it; the ceiling cell does), which shows progress while success is still 0. `floors` (floor.json) adds a dotted
    line at what the zero action scores on the same eval seeds. `smooth`: each seed's trailing mean over this many
    evals before the mean over seeds (1 = the raw evals)."""
    floors = floors or {}
    # Every panel of the gathered grid's tasks (all three for Fig. 3), as the paper draws it, even before its runs
    # exist; a one-task folder (e.g. a run extended past its budget) gets its one panel.
    tasks = [t for t in TASKS if budgets is None or t in budgets]
    dense = any(c.dense is not None for curves in results.values() for c in curves)
    rows = 2 if dense else 1
    fig, axes = pyplot().subplots(rows, len(tasks), figsize=(5 * len(tasks), 3.8 * rows), squeeze=False)
    for col, task in enumerate(tasks):
        for row, metric in enumerate(["success", "dense"][:rows]):
            ax = axes[row, col]
            _draw_cells(ax, task, results, metric, smooth)
            if metric == "success" and task in floors:
                ax.axhline(floor_on_eval_seeds(floors[task]), color="gray", ls=":", lw=1.2,
                           label="zero action (floor, same eval seeds)")
            ax.set_title(task if row == 0 else f"{task}: dense return (measured, not trained on)")
            ax.set_xlabel("agent steps")
            if budgets and task in budgets:
                ax.set_xlim(0, budgets[task])
            if metric == "success":
                style_success_axis(ax)
            else:  # symlog: one success's bonus (hammer: ~+2000 on a 10-episode mean) would flatten the rest
                if ax.get_lines():
                    ax.set_yscale("symlog", linthresh=100)
                ax.set_ylabel("eval dense return (simulator, symlog)")
                ax.grid(alpha=0.3)
            if ax.get_lines():
                if row == 0:  # the same colours below
                    ax.legend(fontsize=7, loc="upper left")
            else:
                ax.text(0.5, 0.5, "no runs yet", ha="center", va="center", transform=ax.transAxes, color="gray")
    fig.suptitle(textwrap.fill(title, 56 * len(tasks)))  # ~56 characters fit over one 5-inch panel
    return save_figure(fig, out_png)


def _fmt(ms: tuple[float, float]) -> str:
    m, h = ms
    return f"{m:.0f}" if np.isnan(h) else f"{m:.0f} ± {h:.0f}"


def dense_evidence(stats: dict[tuple[str, str], CellStats], cells: list[tuple[str, str]]) -> str:
    """The dense return at the end of each finished cell in `cells` (measured only; not what the verdicts use)."""
    parts = [f"{t} {c[0]} {_fmt(s.dense_final)} (n={s.n})" for t, c in cells
             if (s := stats.get((t, c))) is not None and s.dense_final is not None]
    return "; ".join(parts) or "–"


def findings(stats: dict[tuple[str, str], CellStats],
             floors: dict[str, float] | None = None,
             tasks: tuple[str, ...] | list[str] = TASKS) -> list[tuple[str, str, str, list[tuple[str, str]]]]:
    """The paper's five findings with our verdict: (finding, verdict, evidence, the (task, config) cells compared).
    Verdicts use final success (mean over >= 2 finished seeds). With 2-4 seeds a t-interval is too wide to separate
    anything (t = 12.7 for 2), so a difference counts when the means differ by >= 20 points and every seed of one is
    above every seed of the other. `floors` (task -> % the zero action scores on the same eval seeds, 0 where not
    measured): a configuration "fails" when it ends less than 10 points above its task's floor. `tasks`: the grid's
    tasks, which the evidence names."""
    floors = floors or {}
    def get(task, config, min_seeds=2):
        s = stats.get((task, config))
        return s if s is not None and s.n >= min_seeds else None

    def apart(hi: CellStats, lo: CellStats) -> bool:
        return hi.final[0] - lo.final[0] >= 20 and min(hi.finals) > max(lo.finals)

    def ev(task, config):
        s = stats.get((task, config))
        return f"{task} {config[0]} {_fmt(s.final)} % (n={s.n})" if s else f"{task} {config[0]} –"

    out = []
    # "Fails" is judged on one seed too (a grid may afford only one (a) seed); the verdict then says so.
    a = [get(t, "a_sparse", min_seeds=1) for t in tasks]
    present = [s for s in a if s is not None]
    verdict = ("not yet measurable" if not present else
               "reproduced" if all(s.final[0] < floors.get(t, 0.0) + 10 for t, s in zip(tasks, a) if s is not None)
               else "not reproduced")
    if present and min(s.n for s in present) == 1:
        verdict += " (on 1 seed)"
    evidence = "; ".join(ev(t, "a_sparse") + (f" (zero-action floor {floors[t]:.0f} %)" if floors.get(t) else "")
                         for t in tasks)
    out.append(("sparse TD-MPC (a) fails", verdict, evidence,
                [(t, "a_sparse") for t in tasks]))
    pairs = [(get(t, "b_bc"), get(t, "a_sparse")) for t in tasks]
    pairs = [(b, a_) for b, a_ in pairs if b and a_]
    verdict = ("not yet measurable" if not pairs else
               "reproduced" if all(abs(b.final[0] - a_.final[0]) < 15 for b, a_ in pairs) else "not reproduced")
    if verdict == "reproduced" and all(max(b.finals + a_.finals) == 0 for b, a_ in pairs):
        verdict += ", both at 0 % (every seed of both)"
    out.append(("BC pre-training (b) is marginal", verdict,
                "; ".join(f"{ev(t, 'b_bc')} vs {ev(t, 'a_sparse')}" for t in tasks),
                [(t, c) for t in tasks for c in ("b_bc", "a_sparse")]))
    c, b = get("hammer", "c_vip"), get("hammer", "b_bc")
    verdict = "not yet measurable" if not (c and b) else "reproduced" if apart(c, b) else "not reproduced"
    out.append(("VIP (c) strongly helps hammer", verdict, f"{ev('hammer', 'c_vip')} vs {ev('hammer', 'b_bc')}",
                [("hammer", "c_vip"), ("hammer", "b_bc")]))
    pairs = [(get(t, "d_balanced"), get(t, "c_vip")) for t in tasks]
    pairs = [(d, c_) for d, c_ in pairs if d and c_]
    verdict = ("not yet measurable" if not pairs else
               "reproduced" if all(apart(d, c_) for d, c_ in pairs) else
               "partly reproduced" if any(apart(d, c_) for d, c_ in pairs) else "not reproduced")
    out.append(("balanced sampling (d) is critical", verdict,
                "; ".join(f"{ev(t, 'd_balanced')} vs {ev(t, 'c_vip')}" for t in tasks),
                [(t, c) for t in tasks for c in ("d_balanced", "c_vip")]))
    e = get("door", "e_vip_only")
    verdict = "not yet measurable" if not e else "reproduced" if e.final[0] >= 50 else "not reproduced"
    out.append(("VIP-only (e) reaches satisfactory success on door (>= 50 %)", verdict, ev("door", "e_vip_only"),
                [("door", "e_vip_only")]))
    return out


def _floor_note(floors: dict[str, dict], stats: dict[tuple[str, str], CellStats]) -> str:
    """What the floor rows are, and which finished cells end less than 10 points above their task's floor."""
    if not floors:
        return ""
    rates = ", ".join(f"{t} {floor_overall(r):.0f} %" for t, r in floors.items())
    any_rec = next(iter(floors.values()))
    text = (f" Floor rows: what the all-zeros action scores on the runs' own eval seeds (over "
            f"{len(any_rec['successes'])} seeds from {any_rec['seed']}: {rates}; floor.json).")
    near = {t: [c[0] for c in CONFIGS if (st := stats.get((t, c))) is not None
                and st.final[0] < floor_on_eval_seeds(r) + 10] for t, r in floors.items()}
    near = {t: cs for t, cs in near.items() if cs}
    if near:
        text += (" Ending less than 10 points above the floor, so nothing learnt is measurable yet: "
                 + "; ".join(f"{t} ({'), ('.join(cs)})" for t, cs in near.items()) + ".")
    return text


def marks_table(results: dict[tuple[str, str], list[Curve]], budgets: dict[str, int]) -> list[str]:
    """Success at every 10K agent steps from 20K on, for grids whose budget is past 20K (e.g. door to 50K): each seed
    that reached the mark, pooled as 'at end' pools (the evals of the last tenth of the budget before the mark), so
    a longer grid reads at the marks a 20K grid ends at. Running seeds count too (n says how many)."""
    if max(budgets.values(), default=0) <= 20_000:
        return []
    marks = list(range(20_000, max(budgets.values()) + 1, 10_000))
    lines = ["", "Success at the marks (%, mean ± Student-t 95 % half-width over the seeds that reached it, n):", "",
             "| task | configuration | " + " | ".join(f"{m // 1000}K" for m in marks) + " |",
             "|---|---|" + "---|" * len(marks)]
    for (task, config), curves in sorted(results.items(), key=lambda kv: (TASKS.index(kv[0][0]),
                                                                          ALL_CONFIGS.index(kv[0][1]))):
        width = budgets[task] // WINDOW_FRACTION
        cells = []
        for m in marks:
            vals = [window_mean(c, m, width) for c in curves if c.steps and c.steps[-1] + EVAL_SLACK >= m]
            cells.append("–" if m > budgets[task] or not vals else f"{_fmt(mean_ci(vals))} (n={len(vals)})")
        lines.append(f"| {task} | {LABELS[config]} | " + " | ".join(cells) + " |")
    return lines


def write_table(results: dict[tuple[str, str], list[Curve]], budgets: dict[str, int], out_md: Path,
                header: str = "", floors: dict[str, dict] | None = None, configs: tuple[str, ...] = ()) -> Path:
    """results/fig3/README.md: one row per cell (and per task's zero-action floor where `floors` has it), the
    paper's findings beside ours, the stability test. A finding is listed where the grid has every one of the
    configurations it compares (those in `results` or `configs`, the grid's own, also those not started yet)."""
    stats = {k: s for k, v in results.items() if (s := cell_stats(v, budgets[k[0]])) is not None}
    present = [t for t in TASKS if any(k[0] == t for k in results)] or list(budgets)
    budgets = {t: budgets[t] for t in present if t in budgets}
    floors = {t: r for t, r in (floors or {}).items() if t in TASKS}
    floor_pct = {t: floor_on_eval_seeds(r) for t, r in floors.items()}
    grid_configs = set(configs) | {c for _, c in results}
    intro = Path(out_md).parent / "header.md"  # a hand-written top (the grid's result, date, machine), kept on regather
    if intro.is_file():
        header = intro.read_text().rstrip() + "\n\n" + "\n".join(header.splitlines()[1:]).lstrip("\n")
    lines = [header, "",
             "| task | configuration | finished seeds (unfinished: running or lost) | after BC, step 0 (%) "
             "| success at end (%) | at half budget (%) | AUC (mean success, %) | dense return at end |",
             "|---|---|---|---|---|---|---|---|"]
    for task in TASKS:
        for config in ALL_CONFIGS:
            curves = results.get((task, config), [])
            if not curves:
                continue
            s = stats.get((task, config))
            running = sum(not c.finished for c in curves)
            if s is None:
                lines.append(f"| {task} | {LABELS[config]} | 0 ({running}) | – | – | – | – | – |")
            else:
                dense = "–" if s.dense_final is None else _fmt(s.dense_final)
                bc = "–" if s.bc is None else _fmt(s.bc)
                lines.append(f"| {task} | {LABELS[config]} | {s.n} ({running}) | {bc} | {_fmt(s.final)} "
                             f"| {_fmt(s.half)} | {_fmt(s.auc)} | {dense} |")
        if task in floor_pct:  # constant over steps: the same number in every success column
            f = f"{floor_pct[task]:.0f}"
            lines.append(f"| {task} | floor: the zero action, nothing learnt | – | {f} | {f} | {f} | {f} | – |")
    b0 = next(iter(budgets.values()), 20_000)
    n_eps = "/".join(str(n) for n in sorted({c.n_episodes for v in results.values() for c in v})) or "10"
    lines += ["", "Mean ± Student-t 95 % half-width over finished seeds; budget per task: "
              + ", ".join(f"{t} {b // 1000}K" for t, b in budgets.items()) + " agent steps. 'At end' and 'at half "
              f"budget' are each seed's mean over the evals in the last {100 // WINDOW_FRACTION} % of the budget "
              f"before the mark (at {b0 / 1000:g}K: the evals from {(b0 - b0 // WINDOW_FRACTION) / 1000:g}K to "
              f"{b0 / 1000:g}K), not one {n_eps}-episode eval. 'Dense return' is the "
              "simulator's shaped reward summed over an eval episode, logged for measurement only: (a)-(e) never "
              "train on it (the ceiling row does); it shows progress where success is still 0. 'After BC' is the "
              "eval of the BC-pre-trained policy before the online phase starts (– for (a), which starts from "
              "scratch): online training helps where 'at end' is above it."
              + _floor_note(floors, stats)]
    verdicts = [f"| {f} | {v} | {e} | {dense_evidence(stats, cells)} |"
                for f, v, e, cells in findings(stats, floor_pct, present) if any(t in present for t, _ in cells)
                and all(c in grid_configs for _, c in cells)]
    if verdicts:  # a grid of one configuration (e.g. hammer (d) alone) compares nothing the paper claims
        lines += ["", "| paper's finding | ours | evidence (final success) | dense return at end (measured only) |",
                  "|---|---|---|---|", *verdicts]
    lines += marks_table(results, budgets)
    rows = []
    for (task, config), curves in sorted(results.items()):
        for c in curves:
            st = stability(c, budgets[task] // 2)
            if st is not None and st.mean > 0:
                rows.append(f"| {task} | {LABELS[config]} | {c.seed} | {st.evals} | {st.mean:.0f} | "
                            f"{st.lo:.0f}-{st.hi:.0f} | {st.p_value:.2f} |")
    if rows:
        lines += ["", "Stability over the second half of each run (cells with any success): is the swing between evals "
                  "eval noise? Dispersion test of the evals as binomial draws of one success rate; p well above 0.05 "
                  "means the swings are what the eval's episode count gives.", "",
                  "| task | configuration | seed | evals | pooled success (%) | range (%) | dispersion p |",
                  "|---|---|---|---:|---:|---|---:|", *rows]
    out_md = Path(out_md)
    if (out_md.parent / "stability.md").is_file():  # the hand-made checkpoint re-evals (eval noise vs policy)
        lines += ["", "How much of the swing between evals is eval noise, measured by re-evaluating checkpoints: "
                  "[stability.md](stability.md)."]
    out_md.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_md.with_name(f".{out_md.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(out_md)
    return out_md

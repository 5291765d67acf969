"""Pen MPPI expert: success over the target's rotation angle, on consecutive seeds.

For each seed: reset the goal-image pen env (the recording env, at a small image size: rendering does not change
the physics), run the true-simulator MPPI expert for the episode's 50 agent steps, and record whether (and when)
the MoDem success test first holds (pen within 0.075 m of its start, axis dot with the target > 0.95). The target
angle is the angle between the pen's initial axis and the target axis at reset. An episode stops at its first
success (success is sticky, as in MoDem) unless --full, and when the pen is dropped. With --tries N a failed seed is
run again on the same target with another planner seed (seed + 100000 k, as `lerobot-gcvrl-record-demos
--expert-tries`) up to N tries; the row is the first successful try (else the last) and says how many it took.
The target's azimuth (about the vertical, from the pen's initial axis +x) and elevation are recorded too.

    python benchmarks/bench_pen_expert.py --label before --seeds 100-119 [--expert '{"num_samples": 128}'] [--tries 3]
    python benchmarks/bench_pen_expert.py --plot-only

Results are merged into results/demos/pen_expert.json (one entry per label) and plotted to
results/demos/pen_expert.png (success vs target angle per label).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import lerobot_gcvrl  # noqa: F401,E402  (GL backend before mujoco)
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv  # noqa: E402
from lerobot_gcvrl.experts.costs import pen_dropped  # noqa: E402
from lerobot_gcvrl.experts.mppi import MPPIConfig, MPPIExpert  # noqa: E402

OUT = Path("results/demos")
BINS = [(0, 45), (45, 90), (90, 120), (120, 180)]


def parse_seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def target_azimuth_elevation(env) -> tuple[float, float]:
    """The target axis' azimuth about the world z axis (0 = the pen's initial axis, +x) and elevation, in degrees."""
    top, bottom = (env.data.site_xpos[env.model.site(name).id] for name in ("target_top", "target_bottom"))
    target = (top - bottom) / np.linalg.norm(top - bottom)
    return float(np.degrees(np.arctan2(target[1], target[0]))), float(np.degrees(np.arcsin(target[2])))


def run_seed(env, expert, seed: int, full: bool, trace: bool, expert_seed: int | None = None) -> dict:
    t0 = time.perf_counter()
    env.reset(seed=seed)
    expert.reset(env, seed=seed if expert_seed is None else expert_seed)
    p0 = env.task_progress()
    angle = float(np.degrees(np.arccos(np.clip(p0["pen_orien"], -1.0, 1.0))))
    azimuth, elevation = target_azimuth_elevation(env)
    first, best, dropped, steps, success_steps = None, -1.0, False, 0, 0
    rows = []
    for t in range(env.episode_length):
        _, _, _, _, info = env.step(expert.act(env))
        steps = t + 1
        best = max(best, info["pen_orien"])
        success_steps += int(info["is_success"])
        if trace:
            rows.append((steps, round(info["pen_orien"], 3), round(info["pen_dist"], 3)))
        if info["is_success"] and first is None:
            first = steps
            if not full:
                break
        if pen_dropped(env.model, env.data) and first is None:
            dropped = True
            break
    out = {"seed": seed, "initial_dot": round(float(p0["pen_orien"]), 4), "angle_deg": round(angle, 1),
           "target_azimuth_deg": round(azimuth, 1), "target_elevation_deg": round(elevation, 1),
           "success": first is not None, "first_success": first, "best_dot": round(float(best), 4),
           "final_dot": round(float(info["pen_orien"]), 4), "final_dist": round(float(info["pen_dist"]), 4),
           "dropped": dropped, "steps_run": steps, "wall_time_s": round(time.perf_counter() - t0, 1)}
    if full:
        out["success_steps"] = success_steps
        out["final_success"] = bool(info["is_success"])
    if trace:
        out["trace"] = rows
    return out


def run_tries(env, expert, seed: int, tries: int, full: bool, trace: bool) -> dict:
    """Up to `tries` episodes on `seed` (planner seeds seed + 100000 k); the first success, else the last try."""
    wall = 0.0
    for k in range(tries):
        r = run_seed(env, expert, seed, full, trace, expert_seed=seed + 100000 * k)
        wall += r["wall_time_s"]
        if r["success"]:
            break
    return {**r, "tries": k + 1, "wall_time_all_tries_s": round(wall, 1)} if tries > 1 else r


def summarise(rows: list[dict]) -> dict:
    by_bin = {}
    for lo, hi in BINS:
        sel = [r for r in rows if lo <= r["angle_deg"] < hi]
        by_bin[f"{lo}-{hi}"] = {"n": len(sel), "success": sum(r["success"] for r in sel)}
    return {"n": len(rows), "success": sum(r["success"] for r in rows), "by_angle_deg": by_bin,
            "mean_wall_time_s": round(float(np.mean([r["wall_time_s"] for r in rows])), 1) if rows else None,
            **({"tries": [r["tries"] for r in rows]} if rows and "tries" in rows[0] else {})}


def print_table(label: str, rows: list[dict]) -> None:
    print(f"\n== {label}")
    print("| seed | angle (deg) | initial dot | success | first success | best dot | dropped | s |")
    print("|---|---|---|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: r["angle_deg"]):
        print(f"| {r['seed']} | {r['angle_deg']} | {r['initial_dot']} | {r['success']} | {r['first_success']} | "
              f"{r['best_dot']} | {r['dropped']} | {r['wall_time_s']} |")
    s = summarise(rows)
    print(f"success {s['success']}/{s['n']}; by angle: "
          + ", ".join(f"{k}: {v['success']}/{v['n']}" for k, v in s["by_angle_deg"].items()))


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(results)
    fig, ax = plt.subplots(figsize=(7, 3.2 + 0.3 * len(labels)))
    for i, label in enumerate(labels):
        rows = results[label]["seeds"]
        y = np.full(len(rows), i, dtype=float)
        x = np.array([r["angle_deg"] for r in rows])
        ok = np.array([r["success"] for r in rows])
        ax.scatter(x[ok], y[ok], marker="o", color="tab:green", s=40, label="success" if i == 0 else None)
        ax.scatter(x[~ok], y[~ok], marker="x", color="tab:red", s=40, label="failure" if i == 0 else None)
    ax.set_yticks(range(len(labels)))
    ax.set_yticklabels([f"{l}\n{results[l]['summary']['success']}/{results[l]['summary']['n']}" for l in labels])
    ax.axvline(90, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("target rotation: angle between the initial pen axis and the target axis (deg)")
    ax.set_xlim(0, 180)
    ax.set_ylim(-0.6, len(labels) - 0.4)
    ax.set_title("Pen MPPI expert: success within 50 agent steps per seed")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--label", default="current")
    p.add_argument("--seeds", default="100-119")
    p.add_argument("--expert", type=json.loads, default={}, help="MPPIConfig overrides (JSON) on the pen defaults")
    p.add_argument("--full", action="store_true", help="run all 50 steps even after success")
    p.add_argument("--tries", type=int, default=1, help="planner tries per seed (seed + 100000 k) until success")
    p.add_argument("--trace", action="store_true", help="keep per-step (step, dot, dist)")
    p.add_argument("--out", type=Path, default=OUT / "pen_expert.json")
    p.add_argument("--no-save", action="store_true")
    p.add_argument("--plot-only", action="store_true")
    a = p.parse_args()

    results = json.loads(a.out.read_text()) if a.out.exists() else {}
    if not a.plot_only:
        cfg = MPPIConfig.for_task("pen", **a.expert)
        env = GoalImageAdroitEnv(task="pen", image_size=16)  # recording settings, tiny frames
        expert = MPPIExpert("pen", cfg)
        rows = []
        for seed in parse_seeds(a.seeds):
            r = run_tries(env, expert, seed, a.tries, a.full, a.trace)
            rows.append(r)
            print(json.dumps({k: v for k, v in r.items() if k != "trace"}), flush=True)
            if a.trace:
                print("  trace:", r["trace"], flush=True)
        env.close()
        print_table(a.label, rows)
        if not a.no_save:
            results[a.label] = {"expert": cfg.to_dict(), "seeds_arg": a.seeds, "full_episodes": a.full,
                                "tries": a.tries, "date": time.strftime("%Y-%m-%d"),
                                "machine": f"{platform.processor() or platform.machine()}, shared 2-core CPU",
                                "summary": summarise(rows), "seeds": rows}
    if not a.no_save or a.plot_only:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = a.out.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(results, indent=1))
        tmp.replace(a.out)
        for label, res in results.items():
            if a.plot_only:
                print_table(label, res["seeds"])
        if results:
            plot(results, a.out.with_suffix(".png"))
            print(f"wrote {a.out} and {a.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()

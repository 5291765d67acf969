"""Reward-quality benchmark: does V(s; g) track the task's true progress on a fixed held-out set (heldout.py)?

Metrics of one reward model (one training seed) on one task's held-out episodes, for one kind of goal image:
- `rho_progress`: Spearman rho between V(s_t; g) and the task's true progress (heldout.true_progress), pooled over
  every frame s_0..s_T of every held-out episode (expert, BC, random, partial). Ties (e.g. the hammer's nail
  before it moves) get average ranks;
- `auc_value_return`: ROC AUC of the episode's VIP return sum_{t=1..T} V(s_t; g) (the online reward in "value"
  mode) for successful vs failed episodes (MoDem's sticky success: the env's test held at some step);
  `auc_delta_return` the same for the "delta" reward's return V(s_T; g) - V(s_0; g);
- `rho_progress_by_kind`: the pooled rho inside each episode kind;
- `pair_accuracy`: how often V orders two random frames as their true progress does, over pairs whose progress
  differs by more than PAIR_MIN_GAP (door 0.1 rad, hammer 5 mm, pen 0.1 rad). Pooled rho also ranks the many
  frames whose progress is ~0 (door nudged by 0.01 rad, nail untouched) by noise; this number does not.
Over several training seeds of one reward model: mean and min (and std) of each number.

Goal images (`GOALS`): `env` = the episode's rendered goal state (what the env gives the learner); `demo_final` =
the final frame of demo episode 0 (one fixed image for every episode: what a user with one demo could pass as the
goal image); `seed_final` = the final frame of the held-out expert episode of the same seed (the hand where the task
ends in this very scene; its last successful frame when the expert ends outside success; refused for seeds where
the expert never succeeded).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.features import EPISODE_INDEX_KEY, FRAME_INDEX_KEY, SIM_STATE_KEY
from lerobot_gcvrl.reward_eval.heldout import KINDS, HeldoutEpisode, env_goal_image, render_episode
from lerobot_gcvrl.reward_eval.reward_quality import rankdata, spearman_rho
from lerobot_gcvrl.rewards.vip_model import load_vip_encoder
from lerobot_gcvrl.rewards.vip_reward import VIPReward, vip_value

GOALS = ("env", "demo_final", "seed_final")
SUMMARY_KEYS = ("rho_progress", "pair_accuracy", "auc_value_return", "auc_delta_return")


def roc_auc(positive: np.ndarray, negative: np.ndarray) -> float:
    """P(score of a random positive > score of a random negative), ties counted 1/2 (Mann-Whitney U / (n+ n-));
    nan when either class is empty."""
    pos, neg = np.asarray(positive, np.float64).ravel(), np.asarray(negative, np.float64).ravel()
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    ranks = rankdata(np.concatenate([pos, neg]))
    u = ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2
    return float(u / (len(pos) * len(neg)))


# Progress differences that count as "really different" for pair_accuracy (door rad, hammer m, pen rad): random
# actions nudge the door by ~0.01 rad, which pooled rho ranks as seriously as an opened door.
PAIR_MIN_GAP = {"door": 0.1, "hammer": 0.005, "pen": 0.1}


def pair_accuracy(values: np.ndarray, progress: np.ndarray, min_gap: float, n_pairs: int = 200_000,
                  seed: int = 0) -> float:
    """P(V orders two frames as their true progress does | the progress differs by more than min_gap), over random
    frame pairs (fixed seed); ties in V count one half; nan when no pair qualifies."""
    v, p = np.asarray(values, np.float64).ravel(), np.asarray(progress, np.float64).ravel()
    rng = np.random.default_rng(seed)
    i, j = rng.integers(0, len(v), n_pairs), rng.integers(0, len(v), n_pairs)
    dp, dv = p[i] - p[j], v[i] - v[j]
    keep = np.abs(dp) > min_gap
    if not keep.any():
        return float("nan")
    agree = np.sign(dv[keep]) * np.sign(dp[keep])
    return float(np.mean(np.where(agree > 0, 1.0, np.where(agree == 0, 0.5, 0.0))))


def episode_metrics(values: list[np.ndarray], episodes: list[HeldoutEpisode]) -> dict:
    """The benchmark's numbers from V(s_0..s_T; g) of each episode (same order as `episodes`)."""
    if len(values) != len(episodes):
        raise ValueError(f"{len(values)} value curves for {len(episodes)} episodes.")
    for v, ep in zip(values, episodes):
        if len(v) != len(ep):
            raise ValueError(f"{ep.kind} seed {ep.seed}: {len(v)} values for {len(ep)} frames.")
    v_all = np.concatenate(values)
    p_all = np.concatenate([ep.progress for ep in episodes])
    success = np.array([ep.successful for ep in episodes])
    value_return = np.array([float(np.sum(v[1:])) for v in values])
    delta_return = np.array([float(v[-1] - v[0]) for v in values])
    by_kind = {}
    for kind in KINDS:
        idx = [i for i, ep in enumerate(episodes) if ep.kind == kind]
        if idx:
            vk = np.concatenate([values[i] for i in idx])
            pk = np.concatenate([episodes[i].progress for i in idx])
            by_kind[kind] = spearman_rho(vk, pk)
    task = episodes[0].task
    return {
        "rho_progress": spearman_rho(v_all, p_all),
        "pair_accuracy": pair_accuracy(v_all, p_all, PAIR_MIN_GAP.get(task, 0.0)),
        "auc_value_return": roc_auc(value_return[success], value_return[~success]),
        "auc_delta_return": roc_auc(delta_return[success], delta_return[~success]),
        "rho_progress_by_kind": by_kind,
        "n_frames": int(len(v_all)), "n_successful": int(success.sum()), "n_failed": int((~success).sum()),
    }


def aggregate(per_seed: list[dict]) -> dict:
    """mean / min / std over training seeds of each summary number (nan-aware)."""
    out = {"n_seeds": len(per_seed)}
    for stat, fn in (("mean", np.nanmean), ("min", np.nanmin), ("std", np.nanstd)):
        out[stat] = {}
        for key in SUMMARY_KEYS:
            x = np.array([s[key] for s in per_seed], np.float64)
            out[stat][key] = float(fn(x)) if np.isfinite(x).any() else float("nan")
    return out


# ----------------------------------------------------------------------------------------------- reward models
def expand_model_spec(spec: str, random_seeds: list[int]) -> tuple[str, list[tuple[str, int]]]:
    """"NAME=SOURCE" -> (NAME, [(source, torch seed), ...]), one entry per training seed of the reward model.

    SOURCE: `random...` (load_vip_encoder's random-init baselines; one per --random-seeds torch seed), a
    comma-separated list of checkpoints (one per training seed), a folder holding seed_*/ subfolders (what
    `lerobot-gcvrl-train-vip --ensemble-seeds` writes; each member is one seed), or any one load_vip_encoder source.
    """
    if "=" not in spec:
        raise ValueError(f"--model must be NAME=SOURCE, got {spec!r}.")
    name, source = spec.split("=", 1)
    if source.startswith("random"):
        return name, [(source, s) for s in random_seeds]
    if "," in source:
        return name, [(s.strip(), 0) for s in source.split(",") if s.strip()]
    path = Path(source).expanduser()
    if path.is_dir() and not (path / "model.safetensors").exists() and not (path / "model.pt").exists():
        members = sorted((p for p in path.glob("seed_*") if p.is_dir()),
                         key=lambda p: int(re.sub(r"\D", "", p.name) or 0))
        if members:
            return name, [(str(m), 0) for m in members]
    return name, [(source, 0)]


# ----------------------------------------------------------------------------------------------- frames, goals
def render_heldout(task: str, episodes: list[HeldoutEpisode], image_size: int, goals: tuple[str, ...],
                   dataset_root: str | Path | None = None,
                   camera: str = "view_1") -> tuple[list[np.ndarray], dict[str, list[np.ndarray]]]:
    """Frames of every episode and, per goal kind, each episode's goal image, all at image_size through camera."""
    env = GoalImageAdroitEnv(task=task, image_size=image_size, camera=camera)
    try:
        frames = [render_episode(env, ep) for ep in episodes]
        out: dict[str, list[np.ndarray]] = {}
        for goal in goals:
            if goal == "env":
                cache = {s: env_goal_image(env, s) for s in {ep.seed for ep in episodes}}
                out[goal] = [cache[ep.seed] for ep in episodes]
            elif goal == "demo_final":
                img = demo_final_frame(env, dataset_root)
                out[goal] = [img for _ in episodes]
            elif goal == "seed_final":
                experts = {ep.seed: (ep, f) for ep, f in zip(episodes, frames) if ep.kind == "expert"}
                missing = {ep.seed for ep in episodes} - set(experts)
                if missing:
                    raise ValueError(f"seed_final goals need an expert episode of every seed; missing {sorted(missing)}.")
                out[goal] = [final_goal_frame(*experts[ep.seed]) for ep in episodes]
            else:
                raise ValueError(f"Unknown goal {goal!r}; choose from {GOALS}.")
    finally:
        env.close()
    return frames, out


def final_goal_frame(expert: HeldoutEpisode, frames: np.ndarray) -> np.ndarray:
    """The expert episode's final frame, or its last success frame when it ends outside success. A seed whose
    expert never succeeded has no such goal image (its final frame shows a failure): refused."""
    if not expert.success.any():
        raise ValueError(f"seed_final: the {expert.task} expert never succeeded on seed {expert.seed}, so no frame of "
                         "it shows the task done; use the env or demo_final goal, or a held-out set whose experts "
                         "all succeed.")
    if expert.success[-1]:
        return frames[-1]
    return frames[int(np.flatnonzero(expert.success)[-1])]


def demo_final_frame(env, dataset_root: str | Path | None, episode: int = 0) -> np.ndarray:
    """The final frame of a demo episode, re-rendered from its stored sim state through env's camera."""
    if dataset_root is None:
        raise ValueError("demo_final goals need the demo dataset (--dataset).")
    files = sorted(Path(dataset_root, "data").rglob("*.parquet"))
    if not files:
        raise FileNotFoundError(f"No parquet files under {dataset_root}/data.")
    for f in files:
        table = pq.read_table(f, columns=[EPISODE_INDEX_KEY, FRAME_INDEX_KEY, SIM_STATE_KEY])
        ep = table[EPISODE_INDEX_KEY].to_numpy()
        if (ep == episode).any():
            rows = np.flatnonzero(ep == episode)
            last = rows[np.argmax(table[FRAME_INDEX_KEY].to_numpy()[rows])]
            env.reset(seed=0)
            env.set_sim_state(np.asarray(table[SIM_STATE_KEY][int(last)].as_py()))
            return env.camera_frame()
    raise ValueError(f"Episode {episode} not found in {dataset_root}.")


# ----------------------------------------------------------------------------------------------- running
def evaluate_model(sources: list[tuple[str, int]], episodes: list[HeldoutEpisode], frames: list[np.ndarray],
                   goals: dict[str, list[np.ndarray]], device: str = "cpu", batch_size: int = 64) -> tuple[dict, dict]:
    """Per goal kind: per-seed metrics and their aggregate; also the first seed's value curves (for plots)."""
    per_goal: dict[str, list[dict]] = {g: [] for g in goals}
    curves: dict[str, list[np.ndarray]] = {}
    for i, (src, torch_seed) in enumerate(sources):
        torch.manual_seed(torch_seed)
        reward = VIPReward(load_vip_encoder(src, device=device), batch_size=batch_size)
        embeddings = [reward.embed(f) for f in frames]  # once per frame, whatever the goal
        for g, goal_images in goals.items():
            values = [vip_value(e, reward.goal_embedding(gi)).numpy().astype(np.float64)
                      for e, gi in zip(embeddings, goal_images)]
            per_goal[g].append({"source": src, "torch_seed": torch_seed, **episode_metrics(values, episodes)})
            if i == 0:
                curves[g] = values
    result = {g: {"per_seed": rows, **aggregate(rows)} for g, rows in per_goal.items()}
    return result, curves


def plot_value_vs_progress(task: str, episodes: list[HeldoutEpisode], curves: dict[str, dict[str, list[np.ndarray]]],
                           results: dict[str, dict], path: str | Path, progress_label: str = "true progress") -> Path:
    """One panel per (reward model, goal): V(s; g) of the first training seed against true progress, coloured by
    episode kind."""
    import matplotlib  # lazy: matplotlib takes ~1 s to import, for plots only; Agg before pyplot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = dict(zip(KINDS, ("tab:green", "tab:blue", "tab:gray", "tab:orange", "tab:red")))
    models = list(curves)
    goals = sorted({g for m in models for g in curves[m]}, key=lambda g: GOALS.index(g) if g in GOALS else 99)
    fig, axes = plt.subplots(len(models), len(goals), figsize=(4.2 * len(goals), 3.0 * len(models)), dpi=80,
                             squeeze=False)
    for r, model in enumerate(models):
        for c, goal in enumerate(goals):
            ax = axes[r][c]
            if goal not in curves[model]:
                ax.axis("off")
                continue
            for kind in KINDS:
                idx = [i for i, ep in enumerate(episodes) if ep.kind == kind]
                if idx:
                    ax.scatter(np.concatenate([episodes[i].progress for i in idx]),
                               np.concatenate([curves[model][goal][i] for i in idx]), s=4, alpha=0.5,
                               color=colours[kind], label=kind, lw=0)
            agg = results[model]["goals"][goal]
            first = agg["per_seed"][0]
            ax.set_title(f"{model}\ngoal {goal}: rho {first['rho_progress']:.2f}, pairs {first['pair_accuracy']:.2f}, "
                         f"AUC {first['auc_value_return']:.2f} (seed 1/{agg['n_seeds']})", fontsize=7)
            if r == len(models) - 1:
                ax.set_xlabel(progress_label, fontsize=8)
            if c == 0:
                ax.set_ylabel("V(s; g)", fontsize=8)
            ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=6, markerscale=2, loc="best")
    fig.suptitle(f"{task}: VIP value against true progress on the held-out set", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)

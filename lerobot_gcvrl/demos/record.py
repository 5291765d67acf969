"""Record expert demonstrations into a LeRobotDataset, resumably, one staged file per episode.

`record_demos` runs episodes seed after seed (start_seed, start_seed + 1, ...) until `num_episodes` successful
ones exist; with `consecutive` it records exactly seeds start_seed .. start_seed + num_episodes - 1 and keeps every
one of them, successful or not (no selection of the seeds the expert happens to solve). Every finished episode is staged at once in `staging_dir` (seed_XXXXX.npz for successes with all
frames, seed_XXXXX.json for failures, so a rerun skips them too); an interrupted run resumes where it stopped and
loses at most the episode in flight. When enough successes are staged the dataset is (re)written from them.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_gcvrl.demos.episodes import load_episode, save_episode, write_dataset
from lerobot_gcvrl.demos.features import FPS, default_repo_id
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.envs.rollout import Episode, Keep, rollout
from lerobot_gcvrl.experts.costs import pen_dropped
from lerobot_gcvrl.experts.mppi import MPPIConfig, MPPIExpert

log = logging.getLogger(__name__)
RECORD = Keep(frames=True, states=True, sim_states=True)  # a demo frame is re-rendered from its sim state


@dataclass
class RecordConfig:
    task: str = "door"
    num_episodes: int = 5  # successful episodes to keep
    root: Path | None = None  # dataset folder; default datasets/gcvrl_adroit_<task>
    repo_id: str | None = None  # default lerobot_gcvrl/gcvrl_adroit_<task>
    staging_dir: Path | None = None  # per-episode staging; default ~/.cache/lerobot_gcvrl/staging/<root name>
    start_seed: int = 0
    max_attempts: int = 20  # seeds tried at most before giving up
    image_size: int = 224  # recorded size (VIP uses 224; policies resize)
    camera: str = "view_1"
    success_threshold: str = "modem"
    episode_length: int | None = None  # None: the task's MoDem length (door 100, hammer 125, pen 50)
    vcodec: str = "libsvtav1"
    expert: dict = field(default_factory=dict)  # MPPIConfig overrides, e.g. {"num_samples": 16}
    require_success: bool = True  # keep only successful episodes (False: keep all; for tests and debugging)
    consecutive: bool = False  # exactly num_episodes consecutive seeds from start_seed, all kept, full length
    # Exactly these seeds, each required to succeed (within expert_tries), in place of "the first num_episodes
    # successes from start_seed": for a selection rule decided elsewhere (the card's notes should say which).
    seeds: list | None = None
    # Planner tries per seed. A failed episode is run again on the same seed (same target, same start) with another
    # planner RNG seed (seed + 100000 k); the first success is kept, else (consecutive) the last try.
    expert_tries: int = 1
    # Std of Gaussian noise added to every expert action before the env executes it (DART, Laskey et al. 2017): the
    # closed-loop expert then recovers from its own perturbations, so 5 demos show recoveries, not one knife-edge
    # path each. The executed (noisy) action is recorded, so every stored transition is what the simulator did; BC's
    # regression to it still targets the expert's action (zero-mean noise). 0 = the plain expert.
    execution_noise: float = 0.0
    notes: list = field(default_factory=list)  # extra paragraphs for the dataset card (meta "notes")
    progress: bool = True

    def resolved(self) -> "RecordConfig":
        name = f"gcvrl_adroit_{self.task}"
        root = Path(self.root) if self.root is not None else Path("datasets") / name
        staging = self.staging_dir
        if staging is None:
            base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
            staging = base / "lerobot_gcvrl" / "staging" / root.name
        out = RecordConfig(**{**self.__dict__, "root": root, "staging_dir": Path(staging),
                              "repo_id": self.repo_id or default_repo_id(self.task)})
        if not out.execution_noise >= 0:
            raise ValueError(f"execution_noise must be >= 0, got {out.execution_noise}.")
        if out.consecutive:
            out.require_success, out.max_attempts = False, out.num_episodes
        if out.seeds is not None:
            if out.consecutive or not out.seeds or len(set(out.seeds)) != len(out.seeds) or min(out.seeds) < 0:
                raise ValueError(f"seeds must be distinct seeds >= 0 and exclude consecutive, got {out.seeds}.")
            out.seeds, out.num_episodes, out.max_attempts = sorted(out.seeds), len(out.seeds), len(out.seeds)
        return out


class _ExpertActor:
    """The MPPI expert as rollout's actor: its planning copy is reset after each env.reset, with the planner seed."""

    def __init__(self, env, expert, seed: int, execution_noise: float = 0.0):
        self.env, self.expert, self.seed, self.noise = env, expert, seed, execution_noise

    def reset(self) -> None:
        self.expert.reset(self.env, seed=self.seed)
        self.start = {k: round(v, 4) for k, v in self.env.task_progress().items()}  # e.g. the pen's initial axis dot
        self.target = pen_target_direction(self.env) if self.env.task == "pen" else None
        self.rng = np.random.default_rng([self.seed, 7])  # the execution noise: its own stream, per planner seed

    def __call__(self, obs: dict) -> np.ndarray:
        action = self.expert.act(self.env)
        if self.noise > 0:
            action = np.clip(action + self.rng.normal(0.0, self.noise, action.shape), -1.0, 1.0).astype(np.float32)
        return action


def pen_target_direction(env) -> dict:
    """The pen target axis' azimuth about the world z axis (0 = the pen's axis at reset, +x; positive: its +x end
    toward the fingertips, +y) and elevation, in degrees (as benchmarks/bench_pen_expert.py measures them)."""
    top, bottom = (env.data.site_xpos[env.model.site(name).id] for name in ("target_top", "target_bottom"))
    axis = (top - bottom) / np.linalg.norm(top - bottom)
    return {"azimuth_deg": round(float(np.degrees(np.arctan2(axis[1], axis[0]))), 1),
            "elevation_deg": round(float(np.degrees(np.arcsin(np.clip(axis[2], -1.0, 1.0)))), 1)}


def expert_episode(env, expert, seed: int, abort_on_drop: bool = True, expert_seed: int | None = None,
                   execution_noise: float = 0.0) -> Episode:
    """One full-length expert episode from `env.reset(seed=seed)`, one frame per action (pen: stops early once the
    pen is dropped unless not `abort_on_drop`). The planner's RNG is seeded with `expert_seed` (default: `seed`);
    `execution_noise`: RecordConfig.execution_noise."""

    def dropped(e, info) -> bool:  # no planner recovers a dropped pen
        return abort_on_drop and e.task == "pen" and pen_dropped(e.model, e.data) and not info["success_sticky"]

    t0 = time.perf_counter()
    expert_seed = seed if expert_seed is None else int(expert_seed)
    actor = _ExpertActor(env, expert, expert_seed, execution_noise)
    ep = rollout(env, actor, seed, keep=RECORD, stop=dropped).one_per_action()
    ep.info = {"seed": int(seed), "wall_time_s": round(time.perf_counter() - t0, 1), "aborted": ep.stopped,
               "source": "mppi_expert", "initial_progress": actor.start,
               **({"expert_seed": expert_seed} if expert_seed != seed else {}),
               **({"target_direction": actor.target} if actor.target is not None else {})}
    return ep


def _staged(staging: Path) -> dict[int, Path]:
    out = {}
    for p in sorted(staging.glob("seed_*")):
        if p.suffix in (".npz", ".json") and not p.name.endswith(".tmp.npz"):
            out[int(p.stem.split("_")[1])] = p
    return out


def _record_seed(env, expert, cfg: RecordConfig, seed: int) -> Episode:
    """One seed's episode: up to cfg.expert_tries planner seeds, the first success (else the last try) returned,
    with what the failed tries did."""
    failed_tries = []
    for k in range(cfg.expert_tries):
        ep = expert_episode(env, expert, seed, abort_on_drop=not cfg.consecutive, expert_seed=seed + 100000 * k,
                            execution_noise=cfg.execution_noise)
        ep.info["expert_try"] = k + 1
        if ep.success:
            break
        run = {"expert_seed": seed + 100000 * k, "steps": len(ep), "wall_time_s": ep.info["wall_time_s"]}
        if cfg.task == "pen":  # dropped: abandoned for it, or (consecutive) on the floor at the end
            run["pen_dropped"] = bool(ep.info["aborted"] or pen_dropped(env.model, env.data))
        failed_tries.append(run)
        log.info("seed %d: try %d failed", seed, k + 1)
    if failed_tries and cfg.expert_tries > 1:
        ep.info["failed_tries"] = failed_tries
    return ep


def _recording_settings(cfg: RecordConfig, env, expert_cfg) -> dict:
    """What a staging dir's episodes depend on (a staging dir recorded with other settings is refused)."""
    settings = {"task": cfg.task, "image_size": cfg.image_size, "camera": cfg.camera,
                "success_threshold": cfg.success_threshold, "episode_length": env.episode_length,
                "expert": expert_cfg.to_dict()}
    if cfg.consecutive:
        settings["consecutive"] = True  # (absent otherwise: staging dirs of earlier recordings stay valid)
    if cfg.consecutive or cfg.expert_tries > 1:
        settings["expert_tries"] = cfg.expert_tries
    if cfg.execution_noise > 0:
        settings["execution_noise"] = cfg.execution_noise
    settings_file = cfg.staging_dir / "settings.json"
    if settings_file.exists() and json.loads(settings_file.read_text()) != settings:
        raise ValueError(f"Staging dir {cfg.staging_dir} holds episodes recorded with other settings "
                         f"({settings_file}); use another --staging-dir or delete it.")
    settings_file.write_text(json.dumps(settings, indent=2))
    return settings


def _seeds_to_try(cfg: RecordConfig):
    return iter(cfg.seeds if cfg.seeds is not None else range(cfg.start_seed, cfg.start_seed + cfg.max_attempts))


def _stage_episodes(env, expert, cfg: RecordConfig) -> list[int]:
    """Run seeds until cfg.num_episodes episodes are staged; returns the staged seeds kept so far."""
    staged = _staged(cfg.staging_dir)
    wanted = set(cfg.seeds) if cfg.seeds is not None else None
    successes = [s for s, p in staged.items() if p.suffix == ".npz" and s >= cfg.start_seed  # not earlier seeds
                 and (wanted is None or s in wanted)]
    bar = tqdm(total=cfg.num_episodes, initial=min(len(successes), cfg.num_episodes), desc=f"{cfg.task} demos",
               unit="demo", disable=not cfg.progress)
    seeds = _seeds_to_try(cfg)
    try:
        while len(successes) < cfg.num_episodes:
            seed = next(seeds, None)
            if seed is None:
                tried = f"from seeds {cfg.seeds}" if cfg.seeds is not None else \
                    f"after {cfg.max_attempts} seeds from {cfg.start_seed}"
                raise RuntimeError(f"Only {len(successes)}/{cfg.num_episodes} successful {cfg.task} episodes "
                                   f"{tried}; raise --max-attempts, pick other seeds or change the expert.")
            if seed in staged:
                continue
            ep = _record_seed(env, expert, cfg, seed)
            s = ep.summary()
            log.info("seed %d: success=%s first=%s (%.0f s)", seed, ep.success, s["first_success"], s["wall_time_s"])
            bar.set_postfix(seed=seed, ok=ep.success, first=s["first_success"], sec=s["wall_time_s"])
            if (ep.success or not cfg.require_success) and not ep.info["aborted"]:
                save_episode(ep, cfg.staging_dir / f"seed_{seed:05d}.npz")
                successes.append(seed)
                bar.update(1)
            else:
                (cfg.staging_dir / f"seed_{seed:05d}.json").write_text(json.dumps(s))
    finally:
        bar.close()
    return successes


def record_demos(cfg: RecordConfig) -> Path:
    """Record until `cfg.num_episodes` successful episodes are staged, then write the dataset at `cfg.root`."""
    cfg = cfg.resolved()
    cfg.staging_dir.mkdir(parents=True, exist_ok=True)
    env = GoalImageAdroitEnv(task=cfg.task, image_size=cfg.image_size, camera=cfg.camera,
                             episode_length=cfg.episode_length, success_threshold=cfg.success_threshold)
    try:
        expert_cfg = MPPIConfig.for_task(cfg.task, **cfg.expert)
        settings = _recording_settings(cfg, env, expert_cfg)
        successes = _stage_episodes(env, MPPIExpert(cfg.task, expert_cfg), cfg)
    finally:
        env.close()
    return _write_recorded(cfg, env, settings, successes)


def _write_recorded(cfg: RecordConfig, env, settings: dict, successes: list[int]) -> Path:
    staged = _staged(cfg.staging_dir)
    if cfg.consecutive:
        keep = list(range(cfg.start_seed, cfg.start_seed + cfg.num_episodes))
        missing = [s for s in keep if s not in staged or staged[s].suffix != ".npz"]
        if missing:
            raise RuntimeError(f"Seeds {missing} are staged without frames in {cfg.staging_dir} (an earlier "
                               "non-consecutive recording?); use another --staging-dir.")
    else:
        keep = sorted(successes)[: cfg.num_episodes]
    episodes = [load_episode(staged[s]) for s in keep]
    failed = [json.loads(p.read_text()) for s, p in staged.items() if p.suffix == ".json"
              and cfg.start_seed <= s < max(keep)]
    metadata = {**settings, "fps": FPS, "sim_state_layout": env.sim_state_layout,
                "task_description": env.task_description, "failed_seeds": [f["seed"] for f in failed]}
    if failed and cfg.expert_tries > 1:  # what each failed seed was like (the card says why it failed)
        metadata["failed_episodes"] = failed
    if cfg.consecutive:
        metadata["seeds"] = f"{keep[0]}-{keep[-1]} (consecutive, every episode kept)"
        metadata["unsuccessful_seeds"] = [e.info["seed"] for e in episodes if not e.success]
    if cfg.seeds is not None:
        metadata["seeds"] = f"{', '.join(map(str, keep))} (chosen: see the notes)"
    if cfg.notes:
        metadata["notes"] = list(cfg.notes)
    return write_dataset(episodes, cfg.root, cfg.repo_id, env.task_description, metadata, cfg.vcodec)

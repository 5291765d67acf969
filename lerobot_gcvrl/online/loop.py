"""Algorithm 1 of the paper: goal-conditioned visual RL from a goal image and a few demos. `train` reads as the
algorithm; each phase is one function:

    Phase 1  bc_pretrain: BC of pi on D_demo (bc_steps), then evaluate the BC-only policy
    Seeding  collect_episode with seed_actor (the BC prior + small noise; random without BC), then
             update(seed_steps) at once (updates_due)
    Phase 2  collect_episode with MPPI planning: step the env, fill in r = r_vip (+ r_sparse), add the episode to
             D_online; then update(episode_length x utd) on batches mixing D_demo and D_online (demo share on a
             schedule); evaluate every eval_freq, checkpoint every save_freq agent steps

Set-up: check_inputs (before anything is loaded), make_run (the parts and the LoopState, fresh or resumed), start.

Built on LeRobot: make_policy / make_pre_post_processors / make_optimizer_and_scheduler, the env from the
`gcvrl_adroit` EnvConfig, `RLTrainer` driving our `TDMPCAlgorithm` with our `BalancedMixer` (a `DataMixer`), and
LeRobot's checkpoint layout.
"""

from __future__ import annotations

import csv
import json
import logging
import resource
import signal
import threading
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from lerobot.common.train_utils import load_training_state
from lerobot.datasets import LeRobotDataset
from lerobot.envs.utils import env_to_policy_features
from lerobot.optim.factory import make_optimizer_and_scheduler
from lerobot.policies import make_policy, make_pre_post_processors
from lerobot.rl import RLTrainer
from lerobot.utils.random_utils import set_seed
from tqdm import tqdm

from lerobot_gcvrl.envs.rollout import Episode, Timer, rollout
from lerobot_gcvrl.machine import cpu_model
from lerobot_gcvrl.online.algorithm import TDMPCAlgorithm, TDMPCAlgorithmConfig
from lerobot_gcvrl.online.buffer import SequenceBuffer
from lerobot_gcvrl.online.checkpoint import load_online_state, resumable_checkpoint, save_online_checkpoint
from lerobot_gcvrl.online.configuration import GCVRLTrainConfig, OnlineConfig
from lerobot_gcvrl.online.demos import load_demo_episodes
from lerobot_gcvrl.online.mixer import BalancedMixer, DemoShareSchedule
from lerobot_gcvrl.online.plots import plot_learning_curves, write_csv
from lerobot_gcvrl.online.rewards import LabelledRewards, TransitionRewards
from lerobot_gcvrl.online.rollout import ONLINE, PolicyActor
from lerobot_gcvrl.online.rollout import evaluate as evaluate_episodes
from lerobot_gcvrl.online.run_lock import LOCK_NAME, RunLock
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec
from lerobot_gcvrl.validation import check_dataset_matches_env, check_dataset_root, check_policy_matches_env

log = logging.getLogger(__name__)
EVAL_FIELDS = ["step", "wall_s", "phase", "success_rate", "avg_return", "avg_dense_return", "n_episodes"]
TRAIN_FIELDS = ["step", "episode", "wall_s", "phase", "return", "vip_return", "success", "demo_share", "updates",
                *(f"loss_{k}" for k in ("total", "consistency", "reward", "value", "model", "pi", "q_mean", "bc")),
                *(f"s_{k}" for k in ("env", "act", "vip", "update", "bc", "eval"))]


def _migrate_csv(path: Path, fields: list[str], max_step: int | None = None) -> None:
    """On resume: rewrite a log written by an older version (other columns) under the current header, so the rows
    appended next line up with it, and drop the rows beyond the checkpoint's step `max_step` (written after the
    checkpoint by a run killed before its next one; the resumed run writes them again)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        same_header = reader.fieldnames == fields
    old_rows = rows if max_step is None else [r for r in rows if not r.get("step") or float(r["step"]) <= max_step]
    if same_header and len(old_rows) == len(rows):
        return
    if len(old_rows) < len(rows):
        log.warning("%s: dropping %d rows beyond the checkpoint's step %d", path, len(rows) - len(old_rows), max_step)
    write_csv(path, old_rows, fields)


def _append_csv(path: Path, row: dict, fields: list[str]) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        if new:
            writer.writeheader()
        writer.writerow(row)


def _to_chw(frames: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(frames.transpose(0, 3, 1, 2))


def build_demo_buffer(demos, rewards: TransitionRewards, image_key: str) -> SequenceBuffer:
    """D_demo: every demo transition relabelled once with the same reward model, each with its own goal."""
    h, w = demos[0].frames.shape[1:3]
    buf = SequenceBuffer(sum(len(d) for d in demos), [image_key], (3, h, w), demos[0].states.shape[1],
                         demos[0].actions.shape[1])
    for d in demos:
        r = rewards.label_demo(d)
        buf.add_episode({image_key: _to_chw(d.frames)}, d.states, d.actions, r.reward, r.sparse, r.vip,
                        d.successes, goal=np.ascontiguousarray(d.goal.transpose(2, 0, 1)))
    return buf


class RandomActor:
    """TD-MPC's seeding without demos: uniform random actions."""

    def __init__(self, action_dim: int, seed: int):
        self.rng, self.action_dim = np.random.default_rng(seed), action_dim

    def __call__(self, obs):
        return self.rng.uniform(-1, 1, self.action_dim).astype(np.float32)


@dataclass
class LoopState:
    """Where Algorithm 1 stands; checkpoints store it as online_state.json (these keys, this meaning)."""

    step: int = 0  # agent steps taken
    episodes: int = 0  # episodes collected
    bc_done: bool = False  # phase 1 finished
    seeded: bool = False  # the seed_steps updates at the end of seeding are done
    updates: int = 0  # gradient updates after phase 1
    wall_s: float = 0.0  # wall-clock seconds of the run so far (written at each checkpoint)
    next_eval: int = 0  # agent step of the next eval
    next_save: int = 0  # agent step of the next checkpoint
    mixer_rng: dict | None = None  # the BalancedMixer's numpy bit-generator state
    bc_success: float | None = None  # success rate of the BC-only policy after phase 1
    # Prioritized replay: the demo buffer's priorities (it is rebuilt from the dataset at resume; the online
    # buffer's priorities are saved with it).
    demo_priorities: list | None = None

    @classmethod
    def start(cls, oc: OnlineConfig) -> "LoopState":
        return cls(next_eval=oc.eval_freq, next_save=oc.save_freq)

    @classmethod
    def from_dict(cls, d: dict) -> "LoopState":
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d or f.name not in _PER_STATE})

    def to_dict(self) -> dict:
        # Without prioritized replay the file keeps the keys it always had (older code resumes from it).
        return {k: v for k, v in asdict(self).items() if k not in _PER_STATE or v is not None}


_PER_STATE = {"demo_priorities"}  # only in checkpoints of prioritized-replay runs


@dataclass
class Run:
    """Everything one training run is built from (LeRobot parts, env, rewards, buffers) plus its loop state."""

    cfg: GCVRLTrainConfig
    out: Path
    policy: torch.nn.Module
    pre: object
    post: object
    optimizer: torch.optim.Optimizer
    scheduler: object
    env: gym.Env
    image_key: str | None  # the camera of D_online; None for a state-only env
    spec: WindowSpec
    timer: Timer
    rewards: TransitionRewards
    demos: list
    demo_buffer: SequenceBuffer | None
    online: SequenceBuffer
    state: LoopState
    mixer: BalancedMixer | None = None
    trainer: RLTrainer | None = None
    actor: PolicyActor | None = None
    wandb_logger: object = None
    t_run: float = 0.0
    t_saved: float = 0.0  # perf_counter of the last checkpoint (or of the start)
    last_losses: dict = field(default_factory=dict)
    eval_envs: list = field(default_factory=list)  # made at the first eval

    @property
    def oc(self) -> OnlineConfig:
        return self.cfg.online

    @property
    def episode_length(self) -> int:
        return self.env.unwrapped.episode_length

    def wall(self) -> float:
        return time.perf_counter() - self.t_run


# ---------------------------------------------------------------------------------------------------- set-up
def check_inputs(cfg: GCVRLTrainConfig) -> dict | None:
    """Every input checked before anything is loaded; returns the local dataset's info (None for a hub dataset)."""
    cfg.validate()
    torch.set_num_threads(cfg.num_threads)
    set_seed(cfg.seed)
    if getattr(cfg.env, "goal_image", None):  # a bad goal image fails here, not at gym.make inside the run folder
        from lerobot_gcvrl.envs.adroit import load_goal_image

        load_goal_image(cfg.env.goal_image, cfg.env.image_size)
    if cfg.resume and cfg.checkpoint_path:  # a damaged checkpoint file is named; the newest earlier complete one
        checkpoint = resumable_checkpoint(cfg.checkpoint_path)  # is taken instead
        if checkpoint != cfg.checkpoint_path:
            cfg.checkpoint_path, cfg.policy.pretrained_path = checkpoint, checkpoint / "pretrained_model"
        check_policy_matches_env(cfg.policy, cfg.env, f"The checkpoint {cfg.checkpoint_path}")
    if cfg.dataset is None:  # no demos (e.g. configuration (a) on DMControl)
        return None
    dataset_info = check_dataset_root(cfg.dataset.root, cfg.dataset.repo_id)
    if dataset_info is not None:
        check_dataset_matches_env(cfg.dataset.root, cfg.env, dataset_info)
    return dataset_info


def set_aside_files_of_unfinished_start(out: Path) -> None:
    """A fresh run in an existing folder without checkpoints (cfg.validate refuses one with): a start killed before
    its first checkpoint left logs there. They move to <out>/unfinished-<time>/ (nothing is deleted; the folder
    itself stays, so a mount point or a symlink works too) and the run starts over."""
    if not out.is_dir():
        return
    old = [p for p in out.iterdir() if not p.name.startswith("unfinished-") and p.name != LOCK_NAME]
    if not old:
        return
    aside = out / f"unfinished-{time.strftime('%Y%m%d-%H%M%S')}"
    aside.mkdir()
    for p in old:
        p.rename(aside / p.name)
    print(f"{out} has no checkpoint (a start killed before its first one): {len(old)} of its entries moved to "
          f"{aside}; starting over.")


def make_run(cfg: GCVRLTrainConfig, dataset_info: dict | None) -> Run:
    """LeRobot's parts (dataset, policy, processors, optimizer, env), the rewards, D_demo (relabelled once), D_online
    and the loop state, fresh or from the checkpoint to resume."""
    oc, resuming = cfg.online, bool(cfg.resume and cfg.checkpoint_path)
    device = cfg.policy.device or "cpu"
    dataset = (None if cfg.dataset is None else
               LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root, revision=cfg.dataset.revision))
    if not cfg.policy.input_features:
        # The learner sees what the env renders online (e.g. 84 px), not the dataset's 224 px recordings: demos are
        # re-rendered in that view (online/demos.py).
        cfg.policy.input_features = {k: v for k, v in env_to_policy_features(cfg.env).items()
                                     if k.startswith("observation.")}
    # Without a dataset the env's features make the policy (LeRobot's make_policy(env_cfg=...)).
    policy = (make_policy(cfg.policy, env_cfg=cfg.env) if dataset is None
              else make_policy(cfg.policy, ds_meta=dataset.meta))
    proc_kwargs = {} if resuming or dataset is None else {"dataset_stats": dataset.meta.stats}
    pre, post = make_pre_post_processors(cfg.policy, pretrained_path=cfg.policy.pretrained_path if resuming else None,
                                         **proc_kwargs)
    optimizer, scheduler = make_optimizer_and_scheduler(cfg, policy)
    env = gym.make(cfg.env.gym_id, disable_env_checker=True, **cfg.env.gym_kwargs)
    base_env = env.unwrapped
    # Windows of the tdmpc phase whatever phase the config starts in (a bc-phase config, e.g. a lerobot-train BC
    # checkpoint, asks for BC's shorter windows); phase 1 reads its o_0 stack and a_0 from the same windows.
    policy.set_phase("tdmpc")
    spec = policy.config.window
    if dataset_info is not None:
        check_dataset_matches_env(cfg.dataset.root, cfg.env, dataset_info, sim_state_size=base_env.sim_state_size)

    rewards = TransitionRewards(oc, device=device)
    need_demos = oc.bc_pretrain or oc.uses_demos_online
    demos = (load_demo_episodes(dataset, base_env, oracle_rewards=oc.oracle_dense_reward)
             if need_demos or rewards.needs_calibration else [])
    if rewards.needs_calibration:
        rewards.calibrate(demos)
    image_key = policy.config.camera_keys[0] if policy.config.camera_keys else None  # None: state-only
    demo_buffer = build_demo_buffer(demos, rewards, image_key) if demos else None

    # At least one episode: a BC-only run (agent_steps 0) or a budget shorter than an episode still holds one.
    capacity = oc.buffer_capacity or max(oc.agent_steps, base_env.episode_length)
    state, online = LoopState.start(oc), None
    if resuming:
        state_dict, online = load_online_state(cfg.checkpoint_path, capacity)
        state = LoopState.from_dict(state_dict)
        # A checkpoint stores the milestone it was written at as next_save (the loop moves it on after saving): move it
        # on here, or a resumed run writes a second checkpoint at its first episode end.
        state.next_save = _due(state.step, state.next_save, oc.save_freq)
        step, optimizer, scheduler = load_training_state(cfg.checkpoint_path, optimizer, scheduler)
        if step != state.step:
            raise RuntimeError(f"Checkpoint step {step} != online state step {state.step}.")
        _apply_config_lr(optimizer, cfg.policy.optimizer_lr)
        log.info("Resumed at agent step %d with %d buffered frames", state.step, len(online) if online else 0)
        out = Path(cfg.output_dir)
        _migrate_csv(out / "eval_log.csv", EVAL_FIELDS, max_step=state.step)
        _migrate_csv(out / "train_log.csv", TRAIN_FIELDS, max_step=state.step)
    if online is None:
        image_shape = (3, cfg.env.image_size, cfg.env.image_size) if image_key else None
        online = SequenceBuffer(capacity, [image_key] if image_key else [], image_shape,
                                base_env.observation_space["agent_pos"].shape[0], base_env.action_space.shape[0])
    need = SequenceBuffer.bytes_needed(capacity, online.image_keys, online.image_shape, online.state_dim,
                                       online.action_dim)
    print(f"online buffer: capacity {capacity} agent steps, {need / 2**20:.0f} MiB when full "
          f"(uint8 images {online.image_shape or 'none: state only'}); demo buffer: "
          f"{0 if demo_buffer is None else len(demo_buffer)} frames")
    return Run(cfg, Path(cfg.output_dir), policy, pre, post, optimizer, scheduler, env, image_key, spec, Timer(),
               rewards, demos, demo_buffer, online, state)


def _apply_config_lr(optimizer: torch.optim.Optimizer, lr: float) -> None:
    """The optimizer state restored at resume holds the learning rate it was saved with; the config's (the saved
    one, or --policy.optimizer_lr given at resume, e.g. to recover from a divergence) is the one that runs."""
    old = {group["lr"] for group in optimizer.param_groups}
    for group in optimizer.param_groups:
        group["lr"] = lr
    if old != {lr}:
        print(f"learning rate {', '.join(f'{v:g}' for v in sorted(old))} -> {lr:g} (--policy.optimizer_lr)")


def start(run: Run) -> None:
    """The balanced mixer, LeRobot's RLTrainer driving our TDMPCAlgorithm, the actor; output dir, W&B, clock."""
    cfg, oc, policy = run.cfg, run.oc, run.policy
    run.mixer = BalancedMixer(run.online, run.demo_buffer if oc.uses_demos_online else None, oc.schedule(), run.spec,
                              seed=cfg.seed, drop_n_last_frames=policy.config.drop_n_last_frames,
                              prioritized=oc.prioritized())
    if run.state.mixer_rng is not None:
        run.mixer.rng.bit_generator.state = run.state.mixer_rng
    if run.state.demo_priorities is not None and run.demo_buffer is not None:
        run.demo_buffer.priorities[: len(run.demo_buffer)] = run.state.demo_priorities
    algorithm = TDMPCAlgorithm(policy, run.optimizer, TDMPCAlgorithmConfig.from_policy_config(policy.config), run.pre,
                               run.scheduler)
    if oc.prioritized_replay:
        algorithm.priority_sink = run.mixer.update_priorities
    run.trainer = RLTrainer(algorithm, run.mixer, cfg.batch_size)
    run.actor = PolicyActor(policy, run.pre, run.post)
    run.out.mkdir(parents=True, exist_ok=True)  # the run starts: every input checked and loaded
    if cfg.wandb.enable:  # LeRobot's own logger; --wandb.mode=offline writes the run under output_dir/wandb
        from lerobot.common.wandb_utils import WandBLogger

        run.wandb_logger = WandBLogger(cfg)
    run.t_run = time.perf_counter() - run.state.wall_s
    run.t_saved = time.perf_counter()


# ---------------------------------------------------------------------------------------------------- phases
def bc_pretrain(run: Run) -> None:
    """Phase 1: BC on D_demo alone (bc_steps updates), then eval the BC-only policy (prior, no planning)."""
    oc, policy, online = run.oc, run.policy, run.online
    if run.demo_buffer is None:
        raise ValueError("bc_pretrain needs demos in the dataset.")
    bc_steps = oc.bc_steps if oc.bc_steps is not None else 2 * len(run.demos) * run.episode_length
    policy.set_phase("bc")
    run.trainer.set_data_mixer(BalancedMixer(SequenceBuffer(1, online.image_keys, online.image_shape, online.state_dim,
                                                            online.action_dim), run.demo_buffer,
                                             DemoShareSchedule("fixed", 1.0), run.spec, seed=run.cfg.seed))
    t0 = time.perf_counter()
    for _ in tqdm(range(bc_steps), desc="phase 1: BC pre-training"):
        run.last_losses = run.trainer.training_step().losses
    run.timer.add("bc", t0)
    policy.sync_target()
    policy.set_phase("tdmpc")
    run.state.bc_done = True
    # The BC-only policy: the reference the online phase must beat.
    run.state.bc_success = evaluate(run, "bc_step_000000", use_prior=True, std=0.0)["success_rate"]
    print(f"BC-only policy success: {100 * run.state.bc_success:.0f}% over {oc.eval_episodes} episodes")


def seed_actor(run: Run):
    """Seeding acts with the BC prior + N(0, seed_noise_std) after phase 1 (None: the policy's prior noise, in the
    train mode collect_episode sets), with uniform random actions without it."""
    if run.oc.bc_pretrain:
        return PolicyActor(run.policy, run.pre, run.post, use_prior=True, std=run.oc.seed_noise_std)
    return RandomActor(run.env.unwrapped.action_space.shape[0], run.cfg.seed + run.state.episodes)


def collect_episode(run: Run, act) -> tuple[Episode, LabelledRewards]:
    """One episode in the env; fill in r = r_vip (+ r_sparse) and add it to D_online."""
    state, policy = run.state, run.policy
    policy.train()
    agent_step = iter(range(state.step, state.step + run.episode_length + 1))

    def on_step():  # the planner's horizon and std schedules follow the agent step
        policy.set_training_step(next(agent_step))

    ep = rollout(run.env, act, seed=run.cfg.seed * 1_000_003 + state.episodes, keep=ONLINE, timer=run.timer,
                 on_step=on_step)
    t0 = time.perf_counter()
    labelled = run.rewards.label(ep.frames, ep.goal, ep.sparse_rewards, ep.oracle_rewards)
    run.timer.add("vip", t0)
    images = {} if run.image_key is None else {run.image_key: _to_chw(ep.frames[:-1])}
    goal = None if ep.goal is None else np.ascontiguousarray(ep.goal.transpose(2, 0, 1))
    run.online.add_episode(images, ep.states[:-1], ep.actions, labelled.reward, labelled.sparse, labelled.vip,
                           ep.successes, goal=goal)
    state.step += len(ep)
    state.episodes += 1
    return ep, labelled


def updates_due(run: Run, episode_len: int) -> int:
    """Updates after an episode: none while seeding, seed_steps at once when it ends, then episode_length x utd
    (without seeding, the first episode gets its episode_length x utd like every other)."""
    state, oc = run.state, run.oc
    if state.step < oc.seed_steps:
        return 0
    seeded_now = not state.seeded and oc.seed_steps > 0
    state.seeded = True
    return oc.seed_steps if seeded_now else int(round(episode_len * oc.utd))


def update(run: Run, n_updates: int) -> None:
    """n TD-MPC updates on batches mixing D_demo and D_online (demo share at the current agent step)."""
    t0 = time.perf_counter()
    run.mixer.set_step(run.state.step)
    for _ in range(n_updates):
        run.last_losses = run.trainer.training_step().losses
    run.state.updates += n_updates
    run.timer.add("update", t0)


def log_episode(run: Run, ep: Episode, labelled: LabelledRewards, seeding: bool) -> None:
    state = run.state
    row = {"step": state.step, "episode": state.episodes, "wall_s": round(run.wall(), 1),
           "phase": "seed" if seeding else "tdmpc", "return": float(ep.sparse_rewards.sum()),
           "vip_return": float(labelled.vip.sum()), "success": ep.success,
           "demo_share": run.mixer.schedule(state.step) if run.oc.uses_demos_online else 0.0,
           "updates": state.updates, **{f"loss_{k}": v for k, v in run.last_losses.items()},
           **{f"s_{k}": round(v, 2) for k, v in run.timer.seconds.items()}}
    _append_csv(run.out / "train_log.csv", row, TRAIN_FIELDS)
    if run.wandb_logger is not None:
        run.wandb_logger.log_dict({k: float(v) for k, v in row.items() if k != "phase"}, step=state.step)


def evaluate(run: Run, tag: str, **select_kwargs) -> dict:
    """eval_episodes on the held-out seeds (planning, or the prior with use_prior=True); eval_log.csv, curve, videos."""
    cfg, oc, state = run.cfg, run.oc, run.state
    t0 = time.perf_counter()
    if not run.eval_envs:  # the first eval_videos envs render videos at eval_video_size
        for i in range(min(oc.eval_batch or oc.eval_episodes, oc.eval_episodes)):
            size = max(oc.eval_video_size, getattr(cfg.env, "image_size", 0)) if i < oc.eval_videos else None
            run.eval_envs.append(gym.make(cfg.env.gym_id, disable_env_checker=True,
                                          **{**cfg.env.gym_kwargs, "render_size": size}))
    eval_actor = PolicyActor(run.policy, run.pre, run.post, **select_kwargs)
    res = evaluate_episodes(run.eval_envs, eval_actor, oc.eval_episodes, oc.eval_seed, run.out / "eval" / tag,
                            oc.eval_videos, desc=f"eval {tag}")
    run.timer.add("eval", t0)
    row = {"step": state.step, "wall_s": round(run.wall(), 1), "phase": tag.split("_")[0],
           "success_rate": res["success_rate"], "avg_return": res["avg_return"],
           "avg_dense_return": round(res["avg_dense_return"], 2), "n_episodes": oc.eval_episodes}
    _append_csv(run.out / "eval_log.csv", row, EVAL_FIELDS)
    if run.wandb_logger is not None:
        run.wandb_logger.log_dict({k: v for k, v in row.items() if k != "phase"}, step=state.step, mode="eval")
        for video in res["videos"][:1]:
            run.wandb_logger.log_video(video, state.step, mode="eval")
    plot_learning_curves({cfg.job_name or "run": run.out / "eval_log.csv"}, run.out / "learning_curve.png",
                         title=f"{cfg.env.task}: {cfg.job_name}", bc_reference=state.bc_success)
    return res


def checkpoint(run: Run, interim: bool = False) -> None:
    """LeRobot's checkpoint layout + D_online + online_state.json (the LoopState). interim: a wall-clock checkpoint
    (online.save_every_min) between step milestones, replaced by the next checkpoint."""
    state = run.state
    state.wall_s = run.wall()
    state.mixer_rng = run.mixer.rng.bit_generator.state
    if run.oc.prioritized_replay and run.demo_buffer is not None:
        state.demo_priorities = run.demo_buffer.priorities[: len(run.demo_buffer)].tolist()
    save_online_checkpoint(run.out, state.step, run.oc.agent_steps, run.cfg, run.policy, run.optimizer, run.scheduler,
                           run.pre, run.post, run.online if run.oc.save_buffer else None, state.to_dict(),
                           keep_buffers=run.oc.keep_buffers, interim=interim)
    run.t_saved = time.perf_counter()
    if interim:
        log.info("checkpoint at agent step %d (%g min since the last one; replaced by the next)", state.step,
                 run.oc.save_every_min)


def checkpoint_overdue(run: Run) -> bool:
    """online.save_every_min minutes of wall clock since the last checkpoint (or the start) have passed."""
    every = run.oc.save_every_min
    return every is not None and time.perf_counter() - run.t_saved >= 60.0 * every


def _due(step: int, next_at: int, every: int) -> int:
    """The next multiple-of-`every` milestone after `step`, from `next_at` on."""
    while next_at <= step:
        next_at += every
    return next_at


def finish(run: Run, eval_success: float | None) -> dict:
    state, wall = run.state, run.wall()
    summary = {
        "agent_steps": state.step, "episodes": state.episodes, "updates": state.updates,
        "wall_s": round(wall, 1), "agent_steps_per_s": round(state.step / max(wall, 1e-9), 2),
        "time_split_s": {k: round(v, 1) for k, v in run.timer.seconds.items()},
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "bc_success": state.bc_success, "final_eval_success": eval_success,
        "buffer_frames": len(run.online),
        # Where it ran: results of one config differ in speed (and in the last digits) across CPUs and precisions.
        "machine": {"cpu": cpu_model(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
                    "bf16": bool(getattr(run.policy, "use_bf16", False))},
    }
    (run.out / "summary.json").write_text(json.dumps(summary, indent=2))
    for e in (run.env, *run.eval_envs):
        e.close()
    return summary


class TerminationRequest:
    """SIGTERM (what SLURM and the sweep send) while the loop runs: remembered, acted on at the next episode end
    (a checkpoint, then exit 143 with the resume command), so no work since the last checkpoint is lost."""

    def __init__(self):
        self.received, self._previous = False, None

    def __enter__(self) -> "TerminationRequest":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._on_signal)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)

    def _on_signal(self, signum, frame) -> None:
        self.received = True
        print("SIGTERM: stopping at the next episode end with a checkpoint", flush=True)


def stop_for_termination(run: Run, saved: bool) -> None:
    if not saved:
        checkpoint(run, interim=True)
    print(f"stopped by SIGTERM at agent step {run.state.step}; checkpoint written. Resume with:\n"
          f"  lerobot-gcvrl-train --config_path {run.out}/checkpoints/last/pretrained_model/train_config.json "
          "--resume=true", flush=True)
    raise SystemExit(143)


# ---------------------------------------------------------------------------------------------------- Algorithm 1
def train(cfg: GCVRLTrainConfig) -> dict:
    """Algorithm 1 in cfg.output_dir, holding its lock (one run per folder), stopping cleanly on SIGTERM."""
    dataset_info = check_inputs(cfg)
    with RunLock(Path(cfg.output_dir)), TerminationRequest() as termination:
        if not cfg.resume:
            set_aside_files_of_unfinished_start(Path(cfg.output_dir))
        return run_algorithm(make_run(cfg, dataset_info), termination)


def run_algorithm(run: Run, termination: TerminationRequest | None = None) -> dict:
    start(run)
    oc, state = run.oc, run.state
    if oc.bc_pretrain and not state.bc_done:
        bc_pretrain(run)  # Phase 1
    run.policy.set_phase("tdmpc")
    if oc.agent_steps == 0:  # a BC-only run: the BC policy, evaluated, saved as the step-0 checkpoint
        if not (run.out / "checkpoints").is_dir():
            checkpoint(run)
        return finish(run, state.bc_success)
    run.trainer.set_data_mixer(run.mixer)
    seeder = seed_actor(run)
    pbar = tqdm(total=oc.agent_steps, initial=state.step, desc="agent steps", dynamic_ncols=True)
    eval_success = None
    while state.step < oc.agent_steps:  # Seeding, then Phase 2
        seeding = state.step < oc.seed_steps
        ep, labelled = collect_episode(run, seeder if seeding else run.actor)
        pbar.update(len(ep))
        update(run, updates_due(run, len(ep)))
        log_episode(run, ep, labelled, seeding)
        last = state.step >= oc.agent_steps
        if state.step >= state.next_eval or last:
            eval_success = evaluate(run, f"step_{state.step:06d}")["success_rate"]
            state.next_eval = _due(state.step, state.next_eval, oc.eval_freq)
        pbar.set_postfix(ep_success=int(ep.success), eval=None if eval_success is None else f"{eval_success:.0%}")
        milestone = state.step >= state.next_save or last
        saving = milestone or checkpoint_overdue(run)
        if saving:
            checkpoint(run, interim=not milestone)
            state.next_save = _due(state.step, state.next_save, oc.save_freq)
        if termination is not None and termination.received and not last:
            stop_for_termination(run, saved=saving)
    pbar.close()
    return finish(run, eval_success)

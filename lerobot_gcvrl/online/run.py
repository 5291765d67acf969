"""One training run, built in one place. check_inputs checks every input before the run folder is touched (and makes
the env, against which the dataset is checked); make_run builds the rest: LeRobot's parts (dataset, policy,
processors, optimizer), the rewards, D_demo (relabelled once), D_online, the balanced mixer, LeRobot's RLTrainer
driving our TDMPCAlgorithm, the actor and the loop state, fresh or from the checkpoint to resume.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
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

from lerobot_gcvrl.demos.loading import load_demo_episodes
from lerobot_gcvrl.envs.rollout import Timer
from lerobot_gcvrl.features import ENV_STATE_KEY
from lerobot_gcvrl.online.algorithm import TDMPCAlgorithm, TDMPCAlgorithmConfig
from lerobot_gcvrl.online.buffer import SequenceBuffer, to_chw
from lerobot_gcvrl.online.checkpoint import load_online_state, resumable_checkpoint
from lerobot_gcvrl.online.configuration import GCVRLTrainConfig, OnlineConfig
from lerobot_gcvrl.online.csv_log import migrate_logs
from lerobot_gcvrl.online.loop_state import LoopState, next_milestone
from lerobot_gcvrl.online.mixer import BalancedMixer
from lerobot_gcvrl.online.rewards import TransitionRewards
from lerobot_gcvrl.online.rollout import PolicyActor
from lerobot_gcvrl.online.run_lock import LOCK_NAME
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec
from lerobot_gcvrl.validation import check_dataset_matches_env, check_dataset_root, check_policy_matches_env

log = logging.getLogger(__name__)


@dataclass
class Run:
    """Everything one training run is built from (LeRobot parts, env, rewards, buffers, mixer, trainer, actor) plus
    its loop state; make_run sets every field, the loop then moves state, timer, last_losses and t_saved on."""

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
    rewards: TransitionRewards
    demos: list
    demo_buffer: SequenceBuffer | None
    online: SequenceBuffer
    state: LoopState
    mixer: BalancedMixer
    trainer: RLTrainer
    actor: PolicyActor  # phase 2's: MPPI planning
    wandb_logger: object  # LeRobot's WandBLogger; None without --wandb.enable
    t_run: float  # perf_counter at wall-clock 0 of the run (a resumed run goes on from its checkpoint's wall_s)
    t_saved: float  # perf_counter of the last checkpoint (or of the start)
    timer: Timer = field(default_factory=Timer)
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


def check_inputs(cfg: GCVRLTrainConfig) -> gym.Env:
    """Every input checked before the run folder is touched; returns the env, made here so that the local dataset is
    checked against it once (shapes, task and the size of its sim state)."""
    cfg.validate()
    torch.set_num_threads(cfg.num_threads)
    set_seed(cfg.seed)
    if getattr(cfg.env, "goal_image", None):  # a bad goal image is named first, by itself
        from lerobot_gcvrl.envs.adroit import load_goal_image  # lazy: mujoco, only for a goal image

        load_goal_image(cfg.env.goal_image, cfg.env.image_size)
    if cfg.resume and cfg.checkpoint_path:  # a damaged checkpoint file is named; the newest earlier complete one
        checkpoint = resumable_checkpoint(cfg.checkpoint_path)  # is taken instead
        if checkpoint != cfg.checkpoint_path:
            cfg.checkpoint_path, cfg.policy.pretrained_path = checkpoint, checkpoint / "pretrained_model"
        check_policy_matches_env(cfg.policy, cfg.env, f"The checkpoint {cfg.checkpoint_path}")
    # None: no demos (e.g. configuration (a) on DMControl) or a hub dataset
    dataset_info = None if cfg.dataset is None else check_dataset_root(cfg.dataset.root, cfg.dataset.repo_id)
    env = gym.make(cfg.env.gym_id, disable_env_checker=True, **cfg.env.gym_kwargs)
    if dataset_info is not None:
        check_dataset_matches_env(cfg.dataset.root, cfg.env, dataset_info,
                                  sim_state_size=env.unwrapped.sim_state_size)
    return env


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


def make_run(cfg: GCVRLTrainConfig, env: gym.Env) -> Run:
    """The run in `env` (from check_inputs), every part built, fresh or from the checkpoint to resume; its output
    folder made and its clock started."""
    oc, resuming = cfg.online, bool(cfg.resume and cfg.checkpoint_path)
    device = cfg.policy.device or "cpu"
    dataset = (None if cfg.dataset is None else
               LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root, revision=cfg.dataset.revision))
    policy, pre, post, optimizer, scheduler = _make_policy_parts(cfg, dataset, resuming)
    # Windows of the tdmpc phase whatever phase the config starts in (a bc-phase config, e.g. a lerobot-train BC
    # checkpoint, asks for BC's shorter windows); phase 1 reads its o_0 stack and a_0 from the same windows.
    policy.set_phase("tdmpc")
    spec = policy.config.window
    rewards = TransitionRewards(oc, device=device)
    need_demos = oc.bc_pretrain or oc.uses_demos_online
    demos = (load_demo_episodes(dataset, env.unwrapped, oracle_rewards=oc.oracle_dense_reward)
             if need_demos or rewards.needs_calibration else [])
    if rewards.needs_calibration:
        rewards.calibrate(demos)
    image_key = policy.config.camera_keys[0] if policy.config.camera_keys else None  # None: state-only
    demo_buffer = build_demo_buffer(demos, rewards, image_key) if demos else None

    # At least one episode: a BC-only run (agent_steps 0) or a budget shorter than an episode still holds one.
    capacity = oc.buffer_capacity or max(oc.agent_steps, env.unwrapped.episode_length)
    state, online = LoopState.start(oc), None
    if resuming:
        state, online, optimizer, scheduler = _resume(cfg, capacity, optimizer, scheduler)
    if online is None:
        online = _empty_online_buffer(cfg, env.unwrapped, image_key, capacity)
    need = SequenceBuffer.bytes_needed(capacity, online.image_keys, online.image_shape, online.state_dim,
                                       online.action_dim)
    print(f"online buffer: capacity {capacity} agent steps, {need / 2**20:.0f} MiB when full "
          f"(uint8 images {online.image_shape or 'none: state only'}); demo buffer: "
          f"{0 if demo_buffer is None else len(demo_buffer)} frames")

    mixer = _make_mixer(cfg, online, demo_buffer, spec, state, policy.config.drop_n_last_frames)
    algorithm = TDMPCAlgorithm(policy, optimizer, TDMPCAlgorithmConfig.from_policy_config(policy.config), pre,
                               scheduler)
    if oc.prioritized_replay:
        algorithm.priority_sink = mixer.update_priorities
    trainer = RLTrainer(algorithm, mixer, cfg.batch_size)
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)  # the run starts: every input checked and loaded
    wandb_logger = None
    if cfg.wandb.enable:  # LeRobot's own logger; --wandb.mode=offline writes the run under output_dir/wandb
        from lerobot.common.wandb_utils import WandBLogger  # wandb: optional and slow to import

        wandb_logger = WandBLogger(cfg)
    return Run(cfg, out, policy, pre, post, optimizer, scheduler, env, image_key, spec, rewards, demos, demo_buffer,
               online, state, mixer, trainer, PolicyActor(policy, pre, post), wandb_logger,
               t_run=time.perf_counter() - state.wall_s, t_saved=time.perf_counter())


def _make_policy_parts(cfg: GCVRLTrainConfig, dataset: LeRobotDataset | None, resuming: bool) -> tuple:
    """LeRobot's policy, pre/post processors, optimizer and scheduler (the state of the last two restored later)."""
    if not cfg.policy.input_features:
        # The learner sees what the env renders online (e.g. 84 px), not the dataset's 224 px recordings: demos are
        # re-rendered in that view (demos/loading.py).
        cfg.policy.input_features = {k: v for k, v in env_to_policy_features(cfg.env).items()
                                     if k.startswith("observation.")}
    # Without a dataset the env's features make the policy (LeRobot's make_policy(env_cfg=...)).
    policy = (make_policy(cfg.policy, env_cfg=cfg.env) if dataset is None
              else make_policy(cfg.policy, ds_meta=dataset.meta))
    proc_kwargs = {} if resuming or dataset is None else {"dataset_stats": dataset.meta.stats}
    pre, post = make_pre_post_processors(cfg.policy, pretrained_path=cfg.policy.pretrained_path if resuming else None,
                                         **proc_kwargs)
    optimizer, scheduler = make_optimizer_and_scheduler(cfg, policy)
    return policy, pre, post, optimizer, scheduler


def _resume(cfg: GCVRLTrainConfig, capacity: int, optimizer, scheduler) -> tuple:
    """The loop state, D_online (None where the checkpoint has no buffer), optimizer and scheduler of the checkpoint;
    the logs cut back to its step."""
    oc = cfg.online
    state_dict, online = load_online_state(cfg.checkpoint_path, capacity)
    state = LoopState.from_dict(state_dict)
    # A checkpoint stores the milestone it was written at as next_save (the loop moves it on after saving): move it
    # on here, or a resumed run writes a second checkpoint at its first episode end.
    state.next_save = next_milestone(state.step, state.next_save, oc.save_freq)
    step, optimizer, scheduler = load_training_state(cfg.checkpoint_path, optimizer, scheduler)
    if step != state.step:
        raise RuntimeError(f"Checkpoint step {step} != online state step {state.step}.")
    _apply_config_lr(optimizer, cfg.policy.optimizer_lr)
    log.info("Resumed at agent step %d with %d buffered frames", state.step, len(online) if online else 0)
    migrate_logs(Path(cfg.output_dir), state.step)
    return state, online, optimizer, scheduler


def _apply_config_lr(optimizer: torch.optim.Optimizer, lr: float) -> None:
    """The optimizer state restored at resume holds the learning rate it was saved with; the config's (the saved
    one, or --policy.optimizer_lr given at resume, e.g. to recover from a divergence) is the one that runs."""
    old = {group["lr"] for group in optimizer.param_groups}
    for group in optimizer.param_groups:
        group["lr"] = lr
    if old != {lr}:
        print(f"learning rate {', '.join(f'{v:g}' for v in sorted(old))} -> {lr:g} (--policy.optimizer_lr)")


def _empty_online_buffer(cfg: GCVRLTrainConfig, base_env, image_key: str | None, capacity: int) -> SequenceBuffer:
    image_shape = (3, cfg.env.image_size, cfg.env.image_size) if image_key else None
    return SequenceBuffer(capacity, [image_key] if image_key else [], image_shape,
                          base_env.observation_space[ENV_STATE_KEY].shape[0], base_env.action_space.shape[0])


def _make_mixer(cfg: GCVRLTrainConfig, online: SequenceBuffer, demo_buffer: SequenceBuffer | None, spec: WindowSpec,
                state: LoopState, drop_n_last_frames: int) -> BalancedMixer:
    """The balanced mixer of phase 2 (and the seeding updates), its RNG and the demo priorities as checkpointed."""
    oc = cfg.online
    mixer = BalancedMixer(online, demo_buffer if oc.uses_demos_online else None, oc.schedule(), spec, seed=cfg.seed,
                          drop_n_last_frames=drop_n_last_frames, prioritized=oc.prioritized())
    if state.mixer_rng is not None:
        mixer.rng.bit_generator.state = state.mixer_rng
    if state.demo_priorities is not None and demo_buffer is not None:
        demo_buffer.priorities[: len(demo_buffer)] = state.demo_priorities
    return mixer


def build_demo_buffer(demos, rewards: TransitionRewards, image_key: str) -> SequenceBuffer:
    """D_demo: every demo transition relabelled once with the same reward model, each with its own goal."""
    h, w = demos[0].frames.shape[1:3]
    buf = SequenceBuffer(sum(len(d) for d in demos), [image_key], (3, h, w), demos[0].states.shape[1],
                         demos[0].actions.shape[1])
    for d in demos:
        r = rewards.label_demo(d)
        buf.add_episode({image_key: to_chw(d.frames)}, d.states, d.actions, r.reward, r.sparse, r.vip,
                        d.successes, goal=np.ascontiguousarray(d.goal.transpose(2, 0, 1)))
    return buf

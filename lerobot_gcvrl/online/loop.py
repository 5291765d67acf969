"""Algorithm 1 of the paper: goal-conditioned visual RL from a goal image and a few demos.

    Phase 1  BC pre-training of pi on the demos                         (bc_pretrain, bc_steps)
    Seeding  act with the BC prior + small noise (random without BC), then seed_steps updates at once
    Phase 2  TD-MPC: plan with MPPI, step the env, fill in r = r_vip (+ r_sparse), add the episode to D_online,
             then episode_length x utd updates on batches mixing D_demo and D_online (demo share on a schedule)

Built on LeRobot: make_policy / make_pre_post_processors / make_optimizer_and_scheduler, the env from the
`gcvrl_adroit` EnvConfig, `RLTrainer` driving our `TDMPCAlgorithm` with our `BalancedMixer` (a `DataMixer`), and
LeRobot's checkpoint layout.
"""

from __future__ import annotations

import csv
import json
import logging
import resource
import time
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

from lerobot_gcvrl.online.algorithm import TDMPCAlgorithm, TDMPCAlgorithmConfig
from lerobot_gcvrl.online.buffer import SequenceBuffer, WindowSpec
from lerobot_gcvrl.online.checkpoint import load_online_state, resumable_checkpoint, save_online_checkpoint
from lerobot_gcvrl.online.configuration import GCVRLTrainConfig
from lerobot_gcvrl.online.demos import load_demo_episodes
from lerobot_gcvrl.online.mixer import BalancedMixer, DemoShareSchedule
from lerobot_gcvrl.online.plots import plot_learning_curves
from lerobot_gcvrl.online.rewards import TransitionRewards
from lerobot_gcvrl.online.rollout import PolicyActor, Timer, evaluate, run_episode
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
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(old_rows)
    tmp.replace(path)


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


def train(cfg: GCVRLTrainConfig) -> dict:
    if not cfg.resume and cfg.output_dir and Path(cfg.output_dir).is_dir() and not any(Path(cfg.output_dir).iterdir()):
        Path(cfg.output_dir).rmdir()  # an empty output_dir (e.g. left by an older failed start) is not a run to keep
    cfg.validate()
    oc = cfg.online
    torch.set_num_threads(cfg.num_threads)
    set_seed(cfg.seed)
    out = Path(cfg.output_dir)  # created only once every input has been checked and loaded (below)
    resuming = bool(cfg.resume and cfg.checkpoint_path)
    device = cfg.policy.device or "cpu"

    # ------------------------------------------------------------------ inputs checked before anything is loaded
    if resuming:  # a damaged checkpoint file is named; the newest earlier complete checkpoint is taken instead
        checkpoint = resumable_checkpoint(cfg.checkpoint_path)
        if checkpoint != cfg.checkpoint_path:
            cfg.checkpoint_path, cfg.policy.pretrained_path = checkpoint, checkpoint / "pretrained_model"
        check_policy_matches_env(cfg.policy, cfg.env, f"The checkpoint {cfg.checkpoint_path}")
    dataset_info = check_dataset_root(cfg.dataset.root, cfg.dataset.repo_id)
    if dataset_info is not None:
        check_dataset_matches_env(cfg.dataset.root, cfg.env, dataset_info)

    # ------------------------------------------------------------------ LeRobot parts: data, policy, processors, env
    dataset = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root, revision=cfg.dataset.revision)
    if not cfg.policy.input_features:
        # The learner sees what the env renders online (e.g. 84 px), not the dataset's 224 px recordings: demos are
        # re-rendered in that view (online/demos.py).
        cfg.policy.input_features = {k: v for k, v in env_to_policy_features(cfg.env).items()
                                     if k.startswith("observation.")}
    policy = make_policy(cfg.policy, ds_meta=dataset.meta)
    proc_kwargs = {} if resuming else {"dataset_stats": dataset.meta.stats}
    pre, post = make_pre_post_processors(cfg.policy, pretrained_path=cfg.policy.pretrained_path if resuming else None,
                                         **proc_kwargs)
    optimizer, scheduler = make_optimizer_and_scheduler(cfg, policy)
    env = gym.make(cfg.env.gym_id, disable_env_checker=True, **cfg.env.gym_kwargs)
    base_env = env.unwrapped
    episode_length = base_env.episode_length
    image_key = policy.config.camera_keys[0]
    # Windows of the tdmpc phase whatever phase the config starts in (a bc-phase config, e.g. a lerobot-train BC
    # checkpoint, asks for BC's shorter windows); phase 1 reads its o_0 stack and a_0 from the same windows.
    policy.set_phase("tdmpc")
    spec = WindowSpec.from_policy_config(policy.config)
    if dataset_info is not None:
        check_dataset_matches_env(cfg.dataset.root, cfg.env, dataset_info, sim_state_size=base_env.sim_state_size)

    # ------------------------------------------------------------------ rewards and demos (relabelled once)
    timer = Timer()
    rewards = TransitionRewards(oc, device=device)
    need_demos = oc.bc_pretrain or oc.uses_demos_online
    demos = load_demo_episodes(dataset, base_env) if need_demos or rewards.needs_calibration else []
    if rewards.needs_calibration:
        rewards.calibrate(demos)
    demo_buffer = build_demo_buffer(demos, rewards, image_key) if demos else None

    # ------------------------------------------------------------------ online buffer and loop state
    capacity = oc.buffer_capacity or oc.agent_steps
    state = {"step": 0, "episodes": 0, "bc_done": False, "seeded": False, "updates": 0, "wall_s": 0.0,
             "next_eval": oc.eval_freq, "next_save": oc.save_freq, "mixer_rng": None, "bc_success": None}
    online = None
    if resuming:
        state, online = load_online_state(cfg.checkpoint_path, capacity)
        step, optimizer, scheduler = load_training_state(cfg.checkpoint_path, optimizer, scheduler)
        if step != state["step"]:
            raise RuntimeError(f"Checkpoint step {step} != online state step {state['step']}.")
        log.info("Resumed at agent step %d with %d buffered frames", state["step"], len(online) if online else 0)
        _migrate_csv(out / "eval_log.csv", EVAL_FIELDS, max_step=state["step"])
        _migrate_csv(out / "train_log.csv", TRAIN_FIELDS, max_step=state["step"])
    if online is None:
        online = SequenceBuffer(capacity, [image_key], (3, cfg.env.image_size, cfg.env.image_size),
                                base_env.observation_space["agent_pos"].shape[0], base_env.action_space.shape[0])
    need = SequenceBuffer.bytes_needed(capacity, [image_key], online.image_shape, online.state_dim, online.action_dim)
    print(f"online buffer: capacity {capacity} agent steps, {need / 2**20:.0f} MiB when full "
          f"(uint8 images {online.image_shape}); demo buffer: "
          f"{0 if demo_buffer is None else len(demo_buffer)} frames")

    mixer = BalancedMixer(online, demo_buffer if oc.uses_demos_online else None, oc.schedule(), spec,
                          seed=cfg.seed, drop_n_last_frames=policy.config.drop_n_last_frames)
    if state["mixer_rng"] is not None:
        mixer.rng.bit_generator.state = state["mixer_rng"]
    algorithm = TDMPCAlgorithm(policy, optimizer, TDMPCAlgorithmConfig.from_policy_config(policy.config), pre,
                               scheduler)
    trainer = RLTrainer(algorithm, mixer, cfg.batch_size)
    actor = PolicyActor(policy, pre, post)
    out.mkdir(parents=True, exist_ok=True)  # the run starts: every input checked and loaded
    wandb_logger = None
    if cfg.wandb.enable:  # LeRobot's own logger; --wandb.mode=offline writes the run under output_dir/wandb
        from lerobot.common.wandb_utils import WandBLogger

        wandb_logger = WandBLogger(cfg)
    t_run = time.perf_counter() - state["wall_s"]
    last_losses: dict[str, float] = {}

    def wall() -> float:
        return time.perf_counter() - t_run

    eval_envs: list = []  # made at the first eval; the first eval_videos render videos at eval_video_size

    def run_eval(tag: str, **select_kwargs) -> dict:
        t0 = time.perf_counter()
        if not eval_envs:
            for i in range(min(oc.eval_batch or oc.eval_episodes, oc.eval_episodes)):
                size = max(oc.eval_video_size, cfg.env.image_size) if i < oc.eval_videos else None
                eval_envs.append(gym.make(cfg.env.gym_id, disable_env_checker=True,
                                          **{**cfg.env.gym_kwargs, "render_size": size}))
        eval_actor = PolicyActor(policy, pre, post, **select_kwargs)
        res = evaluate(eval_envs, eval_actor, oc.eval_episodes, oc.eval_seed, out / "eval" / tag, oc.eval_videos,
                       desc=f"eval {tag}")
        timer.add("eval", t0)
        row = {"step": state["step"], "wall_s": round(wall(), 1), "phase": tag.split("_")[0],
               "success_rate": res["success_rate"], "avg_return": res["avg_return"],
               "avg_dense_return": round(res["avg_dense_return"], 2), "n_episodes": oc.eval_episodes}
        _append_csv(out / "eval_log.csv", row, EVAL_FIELDS)
        if wandb_logger is not None:
            wandb_logger.log_dict({k: v for k, v in row.items() if k != "phase"}, step=state["step"], mode="eval")
            for video in res["videos"][:1]:
                wandb_logger.log_video(video, state["step"], mode="eval")
        plot_learning_curves({cfg.job_name or "run": out / "eval_log.csv"}, out / "learning_curve.png",
                             title=f"{cfg.env.task}: {cfg.job_name}", bc_reference=state["bc_success"])
        return res

    # ------------------------------------------------------------------ Phase 1: BC pre-training
    if oc.bc_pretrain and not state["bc_done"]:
        if demo_buffer is None:
            raise ValueError("bc_pretrain needs demos in the dataset.")
        bc_steps = oc.bc_steps if oc.bc_steps is not None else 2 * len(demos) * episode_length
        policy.set_phase("bc")
        trainer.set_data_mixer(BalancedMixer(SequenceBuffer(1, [image_key], online.image_shape, online.state_dim,
                                                            online.action_dim), demo_buffer,
                                             DemoShareSchedule("fixed", 1.0), spec, seed=cfg.seed))
        t0 = time.perf_counter()
        for _ in tqdm(range(bc_steps), desc="phase 1: BC pre-training"):
            last_losses = trainer.training_step().losses
        timer.add("bc", t0)
        policy.sync_target()
        policy.set_phase("tdmpc")
        state["bc_done"] = True
        # The BC-only policy (prior, no planning): the reference the online phase must beat.
        state["bc_success"] = run_eval("bc_step_000000", use_prior=True, std=0.0)["success_rate"]
        print(f"BC-only policy success: {100 * state['bc_success']:.0f}% over {oc.eval_episodes} episodes")
    policy.set_phase("tdmpc")
    trainer.set_data_mixer(mixer)

    # ------------------------------------------------------------------ Seeding + Phase 2
    seed_actor = (PolicyActor(policy, pre, post, use_prior=True, std=oc.seed_noise_std) if oc.bc_pretrain
                  else RandomActor(base_env.action_space.shape[0], cfg.seed + state["episodes"]))
    pbar = tqdm(total=oc.agent_steps, initial=state["step"], desc="agent steps", dynamic_ncols=True)
    eval_success = None
    while state["step"] < oc.agent_steps:
        seeding = state["step"] < oc.seed_steps
        act = seed_actor if seeding else actor
        policy.train()
        agent_step = iter(range(state["step"], state["step"] + episode_length + 1))

        def on_step():  # the planner's horizon and std schedules follow the agent step
            policy.set_training_step(next(agent_step))

        ep = run_episode(env, act, seed=cfg.seed * 1_000_003 + state["episodes"], timer=timer, on_step=on_step)
        t0 = time.perf_counter()
        labelled = rewards.label(ep.frames, ep.goal, ep.sparse_rewards, ep.dense_rewards)
        timer.add("vip", t0)
        online.add_episode({image_key: _to_chw(ep.frames[:-1])}, ep.states[:-1], ep.actions, labelled.reward,
                           labelled.sparse, labelled.vip, ep.successes,
                           goal=np.ascontiguousarray(ep.goal.transpose(2, 0, 1)))
        state["step"] += len(ep)
        state["episodes"] += 1
        pbar.update(len(ep))

        # Updates: seed_steps at once when seeding ends, then episode_length x utd after every episode.
        n_updates = 0
        if state["step"] >= oc.seed_steps:
            # (without seeding, the first episode gets its episode_length x utd updates like every other)
            seeded_now = not state["seeded"] and oc.seed_steps > 0
            n_updates = oc.seed_steps if seeded_now else int(round(len(ep) * oc.utd))
            state["seeded"] = True
        t0 = time.perf_counter()
        for _ in range(n_updates):
            mixer.set_step(state["step"])
            last_losses = trainer.training_step().losses
        state["updates"] += n_updates
        timer.add("update", t0)

        row = {"step": state["step"], "episode": state["episodes"], "wall_s": round(wall(), 1),
               "phase": "seed" if seeding else "tdmpc", "return": float(ep.sparse_rewards.sum()),
               "vip_return": float(labelled.vip.sum()), "success": ep.success,
               "demo_share": mixer.schedule(state["step"]) if oc.uses_demos_online else 0.0,
               "updates": state["updates"], **{f"loss_{k}": v for k, v in last_losses.items()},
               **{f"s_{k}": round(v, 2) for k, v in timer.seconds.items()}}
        _append_csv(out / "train_log.csv", row, TRAIN_FIELDS)
        if wandb_logger is not None:
            wandb_logger.log_dict({k: float(v) for k, v in row.items() if k != "phase"}, step=state["step"])
        if state["step"] >= state["next_eval"] or state["step"] >= oc.agent_steps:
            eval_success = run_eval(f"step_{state['step']:06d}")["success_rate"]
            while state["next_eval"] <= state["step"]:
                state["next_eval"] += oc.eval_freq
        pbar.set_postfix(ep_success=int(ep.success), eval=None if eval_success is None else f"{eval_success:.0%}")
        if state["step"] >= state["next_save"] or state["step"] >= oc.agent_steps:
            state["wall_s"] = wall()
            state["mixer_rng"] = mixer.rng.bit_generator.state
            save_online_checkpoint(out, state["step"], oc.agent_steps, cfg, policy, optimizer, scheduler, pre, post,
                                   online if oc.save_buffer else None, state)
            while state["next_save"] <= state["step"]:
                state["next_save"] += oc.save_freq
    pbar.close()

    summary = {
        "agent_steps": state["step"], "episodes": state["episodes"], "updates": state["updates"],
        "wall_s": round(wall(), 1), "agent_steps_per_s": round(state["step"] / max(wall(), 1e-9), 2),
        "time_split_s": {k: round(v, 1) for k, v in timer.seconds.items()},
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "bc_success": state["bc_success"], "final_eval_success": eval_success,
        "buffer_frames": len(online),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    for e in (env, *eval_envs):
        e.close()
    return summary

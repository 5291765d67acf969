"""Algorithm 1 of the paper: goal-conditioned visual RL from a goal image and a few demos. `train` reads as the
algorithm; each phase is one function:

    Phase 1  bc_pretrain: BC of pi on D_demo (bc_steps), then evaluate the BC-only policy
    Seeding  collect_episode with seed_actor (the BC prior + small noise; random without BC), then
             update(seed_steps) at once (updates_due; a checkpoint inside the block resumes it)
    Phase 2  collect_episode with MPPI planning: step the env, fill in r = r_vip (+ r_sparse), add the episode to
             D_online; then update(episode_length x utd) on batches mixing D_demo and D_online (demo share on a
             schedule); evaluate every eval_freq, checkpoint every save_freq agent steps

Set-up (online/run.py): check_inputs (before the run folder is touched), make_run (every part and the LoopState,
fresh or resumed).

Built on LeRobot: make_policy / make_pre_post_processors / make_optimizer_and_scheduler, the env from the
`gcvrl_adroit` EnvConfig, `RLTrainer` driving our `TDMPCAlgorithm` with our `BalancedMixer` (a `DataMixer`), and
LeRobot's checkpoint layout.
"""

from __future__ import annotations

import json
import logging
import resource
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from lerobot_gcvrl.envs.rollout import Episode, rollout
from lerobot_gcvrl.machine import cpu_model
from lerobot_gcvrl.online.buffer import to_chw
from lerobot_gcvrl.online.checkpoint import save_online_checkpoint
from lerobot_gcvrl.online.configuration import GCVRLTrainConfig
from lerobot_gcvrl.online.csv_log import (EVAL_FIELDS, EVAL_LOG, TRAIN_FIELDS, TRAIN_LOG, append_csv, episode_fields,
                                         eval_row, train_row)
from lerobot_gcvrl.online.loop_state import next_milestone
from lerobot_gcvrl.online.mixer import DemoSampler
from lerobot_gcvrl.online.plots import plot_learning_curves
from lerobot_gcvrl.online.rewards import LabelledRewards
from lerobot_gcvrl.online.rollout import ONLINE, PolicyActor, RandomActor
from lerobot_gcvrl.online.rollout import evaluate as evaluate_episodes
from lerobot_gcvrl.online.run import Run, check_inputs, make_run, set_aside_files_of_unfinished_start
from lerobot_gcvrl.online.run_lock import RunLock
from lerobot_gcvrl.online.termination import TerminationRequest

log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------------------- phases
def bc_pretrain(run: Run) -> None:
    """Phase 1: BC on D_demo alone (bc_steps updates), then eval the BC-only policy (prior, no planning)."""
    oc, policy = run.oc, run.policy
    if run.demo_buffer is None:
        raise ValueError("bc_pretrain needs demos in the dataset.")
    bc_steps = oc.bc_steps if oc.bc_steps is not None else 2 * len(run.demos) * run.episode_length
    policy.set_phase("bc")
    run.trainer.set_data_mixer(DemoSampler(run.demo_buffer, run.spec, seed=run.cfg.seed))
    t0 = time.perf_counter()
    for _ in tqdm(range(bc_steps), desc="phase 1: BC pre-training"):
        run.last_losses = run.trainer.training_step().losses
    run.timer.add("bc", t0)
    if oc.separate_bc_optimizer:
        run.optimizer.state.clear()  # Adam re-initialises each parameter's moments and step at its next step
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
    images = {} if run.image_key is None else {run.image_key: to_chw(ep.frames[:-1])}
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
    return oc.seed_steps if seeded_now else episode_updates(oc, episode_len)


def episode_updates(oc, episode_len: int) -> int:
    """The updates after each episode of phase 2: episode_length x utd."""
    return int(round(episode_len * oc.utd))


def update(run: Run, termination: TerminationRequest | None = None) -> None:
    """The state.pending_updates TD-MPC updates due after an episode, on batches mixing D_demo and D_online (demo
    share at the current agent step). The seed_steps updates at once can take an hour on a CPU, so inside a block
    the wall-clock checkpoint (online.save_every_min) and SIGTERM act too: a kill loses minutes, not the block."""
    state = run.state
    t0 = time.perf_counter()
    run.mixer.set_step(state.step)
    # the long block gets its own bar (the per-episode ones do not)
    quiet = state.pending_updates <= episode_updates(run.oc, run.episode_length)
    with tqdm(total=state.pending_updates, desc="updates after seeding", leave=False, disable=quiet) as bar:
        while state.pending_updates > 0:
            run.last_losses = run.trainer.training_step().losses
            state.pending_updates -= 1
            state.updates += 1
            bar.update()
            stopping = termination is not None and termination.received
            if state.pending_updates and (stopping or checkpoint_overdue(run)):
                run.timer.add("update", t0)
                checkpoint(run, interim=True)
                t0 = time.perf_counter()
                if stopping:
                    stop_for_termination(run, saved=True)
    run.timer.add("update", t0)


def log_episode(run: Run) -> None:
    """The train_log row of the episode whose updates just ended (state.pending_episode)."""
    state = run.state
    demo_share = run.mixer.schedule(state.step) if run.oc.uses_demos_online else 0.0
    row = train_row(state, run.wall(), state.pending_episode, demo_share, run.last_losses, run.timer.seconds)
    append_csv(run.out / TRAIN_LOG, row, TRAIN_FIELDS)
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
    row = eval_row(state.step, run.wall(), tag, res, oc.eval_episodes)
    append_csv(run.out / EVAL_LOG, row, EVAL_FIELDS)
    if run.wandb_logger is not None:
        run.wandb_logger.log_dict({k: v for k, v in row.items() if k != "phase"}, step=state.step, mode="eval")
        for video in res["videos"][:1]:
            run.wandb_logger.log_video(video, state.step, mode="eval")
    plot_learning_curves({cfg.job_name or "run": run.out / EVAL_LOG}, run.out / "learning_curve.png",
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
    env = check_inputs(cfg)
    with RunLock(Path(cfg.output_dir)), TerminationRequest() as termination:
        if not cfg.resume:
            set_aside_files_of_unfinished_start(Path(cfg.output_dir))
        return run_algorithm(make_run(cfg, env), termination)


def run_algorithm(run: Run, termination: TerminationRequest | None = None) -> dict:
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
    if state.pending_episode is not None:  # resumed inside an episode's update block: end that episode first
        eval_success = end_episode(run, termination, pbar, eval_success)
    while state.step < oc.agent_steps:  # Seeding, then Phase 2
        seeding = state.step < oc.seed_steps
        ep, labelled = collect_episode(run, seeder if seeding else run.actor)
        pbar.update(len(ep))
        state.pending_updates = updates_due(run, len(ep))
        state.pending_episode = episode_fields(ep, labelled, seeding)
        eval_success = end_episode(run, termination, pbar, eval_success)
    pbar.close()
    return finish(run, eval_success)


def end_episode(run: Run, termination: TerminationRequest | None, pbar, eval_success: float | None) -> float | None:
    """After an episode: its updates, its train_log row, the eval and checkpoint milestones, SIGTERM. Returns the
    latest eval's success rate."""
    oc, state = run.oc, run.state
    update(run, termination)
    log_episode(run)
    ep_success = state.pending_episode["success"]
    state.pending_episode = None
    last = state.step >= oc.agent_steps
    if state.step >= state.next_eval or last:
        eval_success = evaluate(run, f"step_{state.step:06d}")["success_rate"]
        state.next_eval = next_milestone(state.step, state.next_eval, oc.eval_freq)
    pbar.set_postfix(ep_success=int(ep_success), eval=None if eval_success is None else f"{eval_success:.0%}")
    milestone = state.step >= state.next_save or last
    saving = milestone or checkpoint_overdue(run)
    if saving:
        checkpoint(run, interim=not milestone)
        state.next_save = next_milestone(state.step, state.next_save, oc.save_freq)
    if termination is not None and termination.received and not last:
        stop_for_termination(run, saved=saving)
    return eval_success

"""Clips for training and judging VIP rewards: from demo datasets, or made with the real env when none exist.

- `dataset_episodes`: every episode of a LeRobotDataset (frames, its goal image, per-frame `next.success`);
- `interpolated_door_episode`: a goal-reaching door episode rendered by interpolating the simulator state from
  the episode's reset state towards its goal state: the hand reaches out (random joint targets), the latch turns,
  the door swings open (hinge to a random final angle past the success angle), with small joint jitter;
- `random_policy_episode`: uniform random actions from reset (the door stays shut), an `envs.rollout.rollout`.
All frames are uint8 HxWx3 renders of the env's camera; the goal image is the env's own goal image.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_gcvrl.demos.loading import load_demo_episodes
from lerobot_gcvrl.envs.rollout import Keep, rollout
from lerobot_gcvrl.envs.tasks import qpos_address
from lerobot_gcvrl.features import EPISODE_INDEX_KEY, GOAL_KEY, IMAGE_KEY, SIM_STATE_KEY, SUCCESS_KEY
from lerobot_gcvrl.reward_eval.reward_quality import Clip
from lerobot_gcvrl.rewards.vip_reward import episode_frames


def _smoothstep(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    x = np.clip((t - t0) / max(t1 - t0, 1e-6), 0.0, 1.0)
    return x * x * (3 - 2 * x)


def interpolated_door_episode(env, seed: int, length: int | None = None) -> Clip:
    """A successful door episode made by state interpolation (see module docstring); env: GoalImageAdroitEnv(door)."""
    from lerobot_gcvrl.envs.camera import OffscreenCamera  # lazy: an EGL/OSMesa context, only for this episode kind

    if env.task != "door":
        raise ValueError(f"interpolated_door_episode needs the door task, got {env.task!r}.")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    goal = env.goal_image.copy()
    model, data = env.model, env.data
    length = length or env.episode_length
    qpos0 = data.qpos.copy()
    hinge, latch = qpos_address(model, "door_hinge"), qpos_address(model, "latch")
    hand = np.array([i for i in range(model.nq) if i not in (hinge, latch)])
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    jnt_of_q = {int(model.jnt_qposadr[j]): j for j in range(model.njnt)}
    hand_lo = np.array([lo[jnt_of_q[i]] for i in hand])
    hand_hi = np.array([hi[jnt_of_q[i]] for i in hand])
    reach = qpos0[hand] + rng.uniform(0.0, 0.5, len(hand)) * (rng.uniform(hand_lo, hand_hi) - qpos0[hand])
    pull = reach + rng.normal(0.0, 0.08, len(hand))
    t = np.arange(length) / (length - 1)
    t_reach = rng.uniform(0.15, 0.35)
    t_latch = t_reach + rng.uniform(0.08, 0.18)
    t_open = t_latch + rng.uniform(0.25, 0.4)
    final_angle = rng.uniform(1.15, 1.57)
    camera = OffscreenCamera(model, "door", env.camera_name, env.image_size, env.image_size)
    frames, success = [], []
    try:
        for k, tk in enumerate(t):
            q = qpos0.copy()
            a_reach, a_pull = _smoothstep(tk, 0.0, t_reach), _smoothstep(tk, t_latch, t_open)
            q[hand] = qpos0[hand] + a_reach * (reach - qpos0[hand]) + a_pull * (pull - reach)
            q[hand] += rng.normal(0.0, 0.005, len(hand))
            q[hand] = np.clip(q[hand], hand_lo, hand_hi)
            q[latch] = 1.0 * _smoothstep(tk, t_reach, t_latch)
            q[hinge] = final_angle * _smoothstep(tk, t_latch, t_open)
            data.qpos[:] = q
            data.qvel[:] = 0.0
            mujoco.mj_forward(model, data)
            frames.append(camera.render(data))
            success.append(env.task_progress()["door_hinge"] >= 1.0)
    finally:
        camera.close()
    return Clip(np.stack(frames), goal, np.array(success), source=f"interp-door-seed{seed}")


def random_policy_episode(env, seed: int, length: int | None = None) -> Clip:
    """Uniform random actions from reset, `length` frames; success per frame from the env's info (none at reset)."""
    rng = np.random.default_rng(seed)

    def act(obs):
        return rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)

    ep = rollout(env, act, seed, keep=Keep(frames=True, states=False), max_steps=(length or env.episode_length) - 1)
    return Clip(ep.frames, ep.goal, np.concatenate([[False], ep.successes]), source=f"random-{env.task}-seed{seed}")


def dataset_episodes(
    dataset,
    episodes: list[int] | None = None,
    image_key: str = IMAGE_KEY,
    goal_key: str = GOAL_KEY,
    success_key: str = SUCCESS_KEY,
    env=None,
) -> list[Clip]:
    """Episodes of a LeRobotDataset as uint8 NHWC frames with their first goal frame and per-frame success.
    With `env` (a GoalImageAdroitEnv of the dataset's task), frames and goal are re-rendered from the stored sim
    states through env's camera at its image size instead of decoded from the videos (any camera of the scene)."""
    if env is not None:
        if SIM_STATE_KEY not in dataset.meta.features:
            raise ValueError(f"Dataset {dataset.repo_id} stores no {SIM_STATE_KEY!r}: its episodes cannot be "
                             f"re-rendered through camera {env.camera_name!r} (only its videos can be used).")

        picked = list(range(dataset.meta.total_episodes)) if episodes is None else list(episodes)
        loaded = load_demo_episodes(dataset, env, episodes=picked)  # renders only the picked episodes
        return [Clip(ep.frames, ep.goal, ep.successes, source=f"{dataset.repo_id}-ep{i}")
                for i, ep in zip(picked, loaded)]

    table = dataset.hf_dataset.with_format(None)
    ep_col = np.asarray(table[EPISODE_INDEX_KEY])
    succ_col = np.asarray(table[success_key], dtype=bool).reshape(len(ep_col), -1)[:, 0] if success_key in table.column_names else None
    out = []
    for ep in range(dataset.meta.total_episodes) if episodes is None else episodes:
        frames = episode_frames(dataset, ep, image_key).permute(0, 2, 3, 1).numpy()
        goal = episode_frames(dataset, ep, goal_key)[0].permute(1, 2, 0).numpy()
        success = None if succ_col is None else succ_col[ep_col == ep]
        out.append(Clip(np.ascontiguousarray(frames), np.ascontiguousarray(goal), success, source=f"{dataset.repo_id}-ep{ep}"))
    return out

"""Online episodes: acting through LeRobot's processors (or at random, for seeding), batched evaluation episodes,
success rates and videos."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation

from lerobot_gcvrl.envs.rollout import Episode, EpisodeRecorder, Keep
from lerobot_gcvrl.features import ENV_PIXELS_KEY, ENV_STATE_KEY
from lerobot_gcvrl.video import write_mp4

# What online episodes and evals keep: frames and states for the buffer, the simulator's diagnostics for the logs.
ONLINE = Keep(frames=True, states=True, diagnostics=True)


def observation_batch(obs: dict) -> dict:
    """One env observation as the batched float dict LeRobot policies take (lerobot's own conversion)."""
    batched = {ENV_STATE_KEY: obs[ENV_STATE_KEY][None]}
    if ENV_PIXELS_KEY in obs:
        batched[ENV_PIXELS_KEY] = {k: v[None] for k, v in obs[ENV_PIXELS_KEY].items()}
    return preprocess_observation(batched)


class RandomActor:
    """TD-MPC's seeding without demos: uniform random actions."""

    def __init__(self, action_dim: int, seed: int):
        self.rng, self.action_dim = np.random.default_rng(seed), action_dim

    def __call__(self, obs):
        return self.rng.uniform(-1, 1, self.action_dim).astype(np.float32)


class PolicyActor:
    """Acts with a LeRobot policy through its pre/post processors, as lerobot-eval's rollout does."""

    def __init__(self, policy, preprocessor, postprocessor, **select_kwargs):
        self.policy, self.pre, self.post, self.kwargs = policy, preprocessor, postprocessor, select_kwargs

    def reset(self) -> None:
        self.policy.reset()

    def __call__(self, obs: dict) -> np.ndarray:
        return self.act_batch([obs])[0]

    def act_batch(self, observations: list[dict]) -> np.ndarray:
        """(n, A) actions for n envs' observations in one policy call (MPPI plans for all of them at once)."""
        stacked = {ENV_STATE_KEY: np.stack([o[ENV_STATE_KEY] for o in observations])}
        if ENV_PIXELS_KEY in observations[0]:  # state-only envs (DMControl) have none
            stacked[ENV_PIXELS_KEY] = {k: np.stack([o[ENV_PIXELS_KEY][k] for o in observations])
                                   for k in observations[0][ENV_PIXELS_KEY]}
        batch = self.pre(preprocess_observation(stacked))
        with torch.no_grad():
            action = self.policy.select_action(batch, **self.kwargs)
        action = self.post(action)
        return action.detach().cpu().numpy().astype(np.float32)


def run_episodes(envs: list, actor: PolicyActor, seeds: list[int], n_videos: int = 0) -> list[Episode]:
    """len(envs) episodes in lockstep, one policy call per step for all of them (the planner's batch dimension);
    the first n_videos record videos. An env whose episode ended keeps its last observation (its actions unused)."""
    actor.reset()
    obs = [env.reset(seed=s)[0] for env, s in zip(envs, seeds)]
    recs = [EpisodeRecorder(env, o, s, replace(ONLINE, video=i < n_videos))
            for i, (env, o, s) in enumerate(zip(envs, obs, seeds))]
    done = [False] * len(envs)
    while not all(done):
        actions = actor.act_batch(obs)
        for i, env in enumerate(envs):
            if done[i]:
                continue
            obs[i], reward, terminated, truncated, info = env.step(actions[i])
            recs[i].step(actions[i], obs[i], reward, info)
            done[i] = terminated or truncated
    return [r.episode() for r in recs]


def evaluate(env, actor: PolicyActor, n_episodes: int, seed: int, out_dir: Path | None = None,
             n_videos: int = 0, desc: str = "eval") -> dict:
    """Success rate and return over n_episodes on seeds seed, seed + 1, ... (policy in eval mode: MPPI acts on its
    mean); per-episode JSON and mp4s (policy view | goal image) under out_dir.

    `env` is one env (episodes one after the other) or a list of envs: then len(env) episodes run at once, planned
    as one batch (on a CPU ~1.8x faster per episode for 10 envs at the CPU config)."""
    from tqdm import tqdm

    envs = list(env) if isinstance(env, (list, tuple)) else [env]
    policy = actor.policy
    was_training = policy.training
    policy.eval()
    episodes, videos = [], []
    t_start = time.perf_counter()
    n_videos = n_videos if out_dir is not None else 0
    with tqdm(total=n_episodes, desc=desc, leave=False) as bar:
        for start in range(0, n_episodes, len(envs)):
            chunk = envs[: min(len(envs), n_episodes - start)]
            seeds = [seed + start + j for j in range(len(chunk))]
            for j, ep in enumerate(run_episodes(chunk, actor, seeds, max(0, n_videos - start))):
                i = start + j
                row = {"episode": i, "seed": seeds[j], "success": ep.success, "return": float(ep.sparse_rewards.sum()),
                       "length": len(ep), "first_success_step": ep.first_success,
                       "dense_return": float(ep.dense_rewards.sum()),
                       **{f"final_{k}": float(v[-1]) for k, v in ep.progress.items()}}
                if ep.video is not None:
                    name = f"eval_episode_{i}_{'success' if ep.success else 'fail'}.mp4"
                    path = write_mp4(Path(out_dir) / "videos" / name, ep.video,
                                     fps=chunk[j].unwrapped.metadata["render_fps"])
                    row["video"] = str(path)
                    videos.append(str(path))
                episodes.append(row)
            bar.update(len(chunk))
    policy.train(was_training)
    result = {
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "avg_return": float(np.mean([e["return"] for e in episodes])),
        "avg_dense_return": float(np.mean([e["dense_return"] for e in episodes])),
        "n_episodes": n_episodes,
        "eval_s": time.perf_counter() - t_start,
        "episodes": episodes,
        "videos": videos,
    }
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        tmp = Path(out_dir) / ".eval_info.json.tmp"
        tmp.write_text(json.dumps(result, indent=2))
        tmp.replace(Path(out_dir) / "eval_info.json")
    return result

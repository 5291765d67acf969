"""The fixed held-out set of the reward benchmark: episodes no reward model is trained on, stored compactly.

Per task, on env seeds HELDOUT_SEED0.. (5000+; the demos use seeds 0-12, train_vip's env-made episodes 0-999,
eval_vip_reward's 1000+), five episodes per seed:

- `expert`: the true-simulator MPPI expert that recorded the demos (full length, never abandoned);
- `bc`: a behaviour-cloning policy (MLP on the simulator's own observation vector, privileged: it is only a
  generator of plausible, mostly failing behaviour, never the learner) trained on the 5 demos, with Gaussian action
  noise (std 0.1);
- `random`: uniform random actions in [-1, 1];
- `partial_random` / `partial_zero`: the expert episode replayed (bit-exact) up to a random agent step k drawn
  uniformly from 1..min(L-1, 2 x the expert's first success step) (L if it never succeeded), so about half of the
  interruptions come before success; then random or zero actions.

An episode is stored as the simulator state after reset and after every agent step (s_0..s_T): qpos, mocap
pose and the model fields randomised at reset (door position, board height, pen target). That is all rendering
and the task measurements read, so frames are re-rendered at any size (`render_episode`) and the file stays small
(about 0.3 MB per task). Per frame it also keeps the env's success test and the task measurements.

True progress per task (`true_progress`): door = hinge angle (rad); hammer = -(nail head distance to its goal)
(m; 0 = driven home); pen = -(angle between the pen axis and the target axis) (rad; 0 = aligned).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.envs.rollout import Keep, rollout
from lerobot_gcvrl.experts.mppi import MPPIConfig, MPPIExpert
from lerobot_gcvrl.features import ACTION_KEY, EPISODE_INDEX_KEY, SIM_STATE_KEY

log = logging.getLogger(__name__)

HELDOUT_SEED0 = 5000
KINDS = ("expert", "bc", "random", "partial_random", "partial_zero")
PROGRESS_DEFINITION = {
    "door": "door hinge angle (rad)",
    "hammer": "-(distance of the nail head to its goal) (m; 0 = driven home)",
    "pen": "-(angle between pen axis and target axis) (rad; 0 = aligned)",
}


def true_progress(task: str, measurements: dict[str, float]) -> float:
    """The task's scalar progress from env.task_progress() (see the module docstring)."""
    if task == "door":
        return float(measurements["door_hinge"])
    if task == "hammer":
        return -float(measurements["nail_dist"])
    if task == "pen":
        return -float(np.arccos(np.clip(measurements["pen_orien"], -1.0, 1.0)))
    raise ValueError(f"Unknown task {task!r}.")


@dataclass
class HeldoutEpisode:
    task: str
    kind: str
    seed: int
    qpos: np.ndarray  # (T+1, nq) float64, s_0..s_T
    mocap: np.ndarray  # (T+1, nmocap * 7) float64: mocap_pos, mocap_quat
    fields: np.ndarray  # (F,) float64: the model fields randomised at reset (env.spec_task.randomised)
    actions: np.ndarray  # (T, A) float32
    success: np.ndarray  # (T+1,) bool, the env's per-step success test (False at s_0)
    progress: np.ndarray  # (T+1,) float64, true_progress
    info: dict = field(default_factory=dict)

    @property
    def successful(self) -> bool:
        """MoDem's sticky episode success: the success test held at some agent step."""
        return bool(self.success[1:].any())

    @property
    def first_success(self) -> int | None:
        hits = np.flatnonzero(self.success)
        return int(hits[0]) if len(hits) else None

    def __len__(self) -> int:
        return len(self.qpos)


# ----------------------------------------------------------------------------------------------- env state
def _fields(env) -> np.ndarray:
    parts = [getattr(env.model, attr)[env._body_id(body)].copy() for attr, body in env.spec_task.randomised]
    return np.concatenate(parts) if parts else np.zeros(0)


def _snapshot(env) -> tuple[np.ndarray, np.ndarray]:
    return env.data.qpos.copy(), np.concatenate([env.data.mocap_pos.ravel(), env.data.mocap_quat.ravel()])


def set_render_state(env, qpos: np.ndarray, mocap: np.ndarray, fields: np.ndarray) -> None:
    """Put env's sim in a stored state (positions only: velocities zero) and recompute kinematics."""
    n = 0
    for attr, body in env.spec_task.randomised:
        arr = getattr(env.model, attr)
        size = arr.shape[1]
        arr[env._body_id(body)] = fields[n : n + size]
        n += size
    env.data.qpos[:] = qpos
    env.data.qvel[:] = 0.0
    k = env.model.nmocap
    env.data.mocap_pos[:] = mocap[: 3 * k].reshape(k, 3)
    env.data.mocap_quat[:] = mocap[3 * k :].reshape(k, 4)
    mujoco.mj_forward(env.model, env.data)


def render_episode(env, ep: HeldoutEpisode) -> np.ndarray:
    """uint8 (T+1, S, S, 3) frames of a stored episode through env's camera (S = env.image_size)."""
    env.reset(seed=ep.seed)
    frames = []
    for q, m in zip(ep.qpos, ep.mocap):
        set_render_state(env, q, m, ep.fields)
        frames.append(env.camera_frame())
    return np.stack(frames)


def env_goal_image(env, seed: int) -> np.ndarray:
    """The env's own goal image of this seed (its rendered goal state) at env.image_size."""
    env.reset(seed=seed)
    return env.render_goal_state()


# ----------------------------------------------------------------------------------------------- recording
def heldout_episode(env, seed: int, actor, kind: str, info: dict | None = None) -> HeldoutEpisode:
    """One full-length episode from env.reset(seed) kept as stored states; actor(env, t) -> action in [-1, 1]."""
    steps = iter(range(env.episode_length))

    def act(obs):
        return np.clip(np.asarray(actor(env, next(steps)), np.float32), -1.0, 1.0)

    def state(e):  # what re-rendering and the benchmark read
        return (*_snapshot(e), true_progress(e.task, e.task_progress()))

    ep = rollout(env, act, seed, keep=Keep(frames=False, states=False, extra=state))
    qpos, mocap, progress = zip(*ep.extra)
    return HeldoutEpisode(env.task, kind, int(seed), np.stack(qpos), np.stack(mocap), _fields(env), ep.actions,
                          np.concatenate([[False], ep.successes]), np.asarray(progress, np.float64), dict(info or {}))


def expert_episode(env, seed: int) -> HeldoutEpisode:
    expert = MPPIExpert(env.task, MPPIConfig.for_task(env.task))

    def actor(e, t):
        if t == 0:  # after the rollout's env.reset: the planning copy must carry this episode's randomisation
            expert.reset(e, seed=seed)
        return expert.act(e)

    t0 = time.perf_counter()
    ep = heldout_episode(env, seed, actor, "expert")
    ep.info["wall_time_s"] = round(time.perf_counter() - t0, 1)
    return ep


def random_actor(env, seed: int):
    rng = np.random.default_rng([seed, 1])
    return lambda e, t: rng.uniform(-1.0, 1.0, e.action_space.shape)


def interrupt_step(expert: HeldoutEpisode, rng: np.random.Generator) -> int:
    """k ~ U{1..min(L-1, 2 x first success)} (L = episode length; first success := L if none)."""
    length = len(expert.actions)
    first = expert.first_success or length
    return int(rng.integers(1, max(2, min(length - 1, 2 * first) + 1)))


def partial_episode(env, expert: HeldoutEpisode, then: str) -> HeldoutEpisode:
    """The expert's actions replayed up to a random step k, then random ('random') or zero ('zero') actions."""
    stream = {"random": 2, "zero": 3}[then]
    k = interrupt_step(expert, np.random.default_rng([expert.seed, stream]))
    after = random_actor(env, expert.seed * 7 + stream) if then == "random" else (lambda e, t: np.zeros(e.action_space.shape))
    ep = heldout_episode(env, expert.seed, lambda e, t: expert.actions[t] if t < k else after(e, t), f"partial_{then}",
                         {"interrupted_at": k})
    replay_ok = bool(np.array_equal(ep.qpos[: k + 1], expert.qpos[: k + 1]))
    if not replay_ok:
        log.warning("%s seed %d: the replayed expert prefix differs from the recorded one.", env.task, expert.seed)
    ep.info["replay_exact"] = replay_ok
    return ep


# ----------------------------------------------------------------------------------------------- BC policy
def demo_observations(env, dataset_root: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sim obs, action, episode index) of every demo frame: sim obs = the inner env's own observation vector,
    recomputed from the stored sim state."""
    files = sorted(Path(dataset_root, "data").rglob("*.parquet"))
    table = pq.read_table(files[0]) if len(files) == 1 else pa.concat_tables([pq.read_table(f) for f in files])
    states = np.stack(table[SIM_STATE_KEY].to_numpy(zero_copy_only=False))
    actions = np.stack(table[ACTION_KEY].to_numpy(zero_copy_only=False)).astype(np.float32)
    episodes = table[EPISODE_INDEX_KEY].to_numpy()
    env.reset(seed=0)
    obs = []
    for s in states:
        env.set_sim_state(s)
        obs.append(env.sim._get_obs())
    return np.asarray(obs, np.float32), actions, episodes


def train_bc(obs: np.ndarray, actions: np.ndarray, seed: int = 0, steps: int = 3000, hidden: int = 256):
    """A small MLP policy obs -> action (tanh), MSE, Adam 1e-3, inputs standardised; returns a numpy callable."""
    torch.manual_seed(seed)
    mean, std = obs.mean(0), obs.std(0) + 1e-6
    x = torch.as_tensor((obs - mean) / std)
    y = torch.as_tensor(actions)
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, hidden),
                              torch.nn.ReLU(), torch.nn.Linear(hidden, y.shape[1]), torch.nn.Tanh())
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        idx = torch.randint(0, len(x), (min(256, len(x)),), generator=gen)
        loss = torch.nn.functional.mse_loss(net(x[idx]), y[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
    net.eval()

    def policy(o: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.as_tensor(((o - mean) / std)[None], dtype=torch.float32))[0].numpy()

    policy.final_loss = float(loss.item())
    return policy


def bc_episode(env, seed: int, policy, noise_std: float = 0.1) -> HeldoutEpisode:
    rng = np.random.default_rng([seed, 4])

    def actor(e, t):
        return policy(e.sim._get_obs().astype(np.float32)) + rng.normal(0, noise_std, e.action_space.shape)

    return heldout_episode(env, seed, actor, "bc", {"noise_std": noise_std})


# ----------------------------------------------------------------------------------------------- storage
def save_episodes(episodes: list[HeldoutEpisode], path: str | Path, meta: dict | None = None) -> Path:
    """All episodes of one task in one compressed npz (frames are not stored: see render_episode)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lengths = np.array([len(e) for e in episodes])
    header = {"meta": meta or {}, "episodes": [{"task": e.task, "kind": e.kind, "seed": e.seed, "info": e.info}
                                               for e in episodes]}
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(
        tmp, header=np.array(json.dumps(header)), lengths=lengths,
        qpos=np.concatenate([e.qpos for e in episodes]), mocap=np.concatenate([e.mocap for e in episodes]),
        fields=np.stack([e.fields for e in episodes]), success=np.concatenate([e.success for e in episodes]),
        progress=np.concatenate([e.progress for e in episodes]),
        actions=np.concatenate([e.actions for e in episodes]),
    )
    tmp.replace(path)
    return path


def load_episodes(path: str | Path) -> tuple[list[HeldoutEpisode], dict]:
    with np.load(path) as z:
        header = json.loads(str(z["header"]))
        bounds = np.r_[0, np.cumsum(z["lengths"])]
        abounds = np.r_[0, np.cumsum(z["lengths"] - 1)]
        out = []
        for i, h in enumerate(header["episodes"]):
            s, e = bounds[i], bounds[i + 1]
            out.append(HeldoutEpisode(h["task"], h["kind"], int(h["seed"]), z["qpos"][s:e], z["mocap"][s:e],
                                      z["fields"][i], z["actions"][abounds[i] : abounds[i + 1]], z["success"][s:e],
                                      z["progress"][s:e], h["info"]))
    return out, header["meta"]


def summary(episodes: list[HeldoutEpisode]) -> list[dict]:
    return [{"kind": e.kind, "seed": e.seed, "length": len(e.actions), "successful": e.successful,
             "first_success": e.first_success, "progress_start": round(float(e.progress[0]), 4),
             "progress_max": round(float(e.progress.max()), 4), "progress_end": round(float(e.progress[-1]), 4),
             **{k: v for k, v in e.info.items() if k in ("interrupted_at", "wall_time_s")}} for e in episodes]


# ----------------------------------------------------------------------------------------------- the whole set
def make_heldout(task: str, seeds: list[int], staging: str | Path, dataset_root: str | Path | None,
                 kinds: tuple[str, ...] = KINDS, image_size: int = 64,
                 episode_length: int | None = None) -> list[HeldoutEpisode]:
    """Record (or load from `staging`, one npz per episode, so an interrupted run resumes) the held-out episodes."""
    staging = Path(staging)
    staging.mkdir(parents=True, exist_ok=True)
    env = GoalImageAdroitEnv(task=task, image_size=image_size, episode_length=episode_length)
    policy = None
    out = []
    try:
        for seed in seeds:
            expert = None
            for kind in ("expert", *[k for k in kinds if k != "expert"]):
                f = staging / f"{kind}_seed{seed}.npz"
                if f.exists():
                    ep = load_episodes(f)[0][0]
                    if len(ep.actions) != env.episode_length:
                        raise ValueError(f"{f} holds a {len(ep.actions)}-step episode, not {env.episode_length}: "
                                         "use another staging folder.")
                else:
                    t0 = time.perf_counter()
                    if kind == "expert":
                        ep = expert_episode(env, seed)
                    elif kind == "bc":
                        if policy is None:
                            if dataset_root is None:
                                raise ValueError("BC episodes need the demo dataset (dataset_root).")
                            obs, act, _ = demo_observations(env, dataset_root)
                            policy = train_bc(obs, act, seed=0)
                            log.info("%s BC trained on %d demo frames (final loss %.4f)", task, len(obs), policy.final_loss)
                        ep = bc_episode(env, seed, policy)
                    elif kind == "random":
                        ep = heldout_episode(env, seed, random_actor(env, seed), "random")
                    elif kind in ("partial_random", "partial_zero"):
                        ep = partial_episode(env, expert, kind.split("_")[1])
                    else:
                        raise ValueError(f"Unknown episode kind {kind!r}; choose from {KINDS}.")
                    save_episodes([ep], f)
                    log.info("%s %s seed %d: success=%s first=%s progress %.3f -> %.3f (%.0f s)", task, kind, seed,
                             ep.successful, ep.first_success, ep.progress[0], ep.progress[-1],
                             time.perf_counter() - t0)
                if kind == "expert":
                    expert = ep
                if kind in kinds:
                    out.append(ep)
    finally:
        env.close()
    return out

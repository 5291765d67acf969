"""Import other people's Adroit demonstrations into our LeRobotDataset layout, re-rendering every frame.

Both formats store the simulator state per step as gymnasium-robotics `get_env_state()` dicts
(door {qpos, qvel, door_body_pos}, hammer {qpos, qvel, board_pos, target_pos}, pen {qpos, qvel, desired_orien}).
Each is restored with the env's own `set_env_state` after dropping the keys gymnasium-robotics 1.4.2 refuses (its
Dict check wants the exact key set: hammer's `target_pos` must go), then the frame is rendered with our camera.
Rewards and success flags are recomputed from the restored states with the env's success test.

- MoDem (`--format modem`): a folder of torch `.pt` dicts (frames, states, actions, rewards, infos) recorded at
  action repeat 2, as MoDem releases them. `infos[i]['env_state']` is aligned with frame i when there is one info
  per frame; with one info per action it is the state after action i (detected by comparing with `states`), and
  frame 0 is the reset state (the model's initial qpos/qvel with the episode's randomised body).
- Minari D4RL (`--format minari`): an hdf5 file (`main_data.hdf5`) with groups `episode_<k>` holding `actions`
  and the per-step state under `infos/state/<key>` (or `state/<key>`), one row per observation. These were recorded
  at action repeat 1; `frame_step` (default 2) keeps every 2nd state and the first action of each pair so the
  result runs at our 50 Hz control rate (an approximation: the second action of each pair is dropped).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_gcvrl.demos.episodes import Episode, write_dataset
from lerobot_gcvrl.demos.features import FPS, default_repo_id

log = logging.getLogger(__name__)

# Keys gymnasium-robotics 1.4.2's set_env_state accepts, per task (method-anchors 4.2).
ENV_STATE_KEYS = {
    "door": ("qpos", "qvel", "door_body_pos"),
    "hammer": ("qpos", "qvel", "board_pos"),
    "pen": ("qpos", "qvel", "desired_orien"),
}


@dataclass
class ImportConfig:
    format: str  # "modem" or "minari"
    source: Path  # modem: folder of .pt files (or one file); minari: the hdf5 file
    task: str
    root: Path  # output dataset folder
    repo_id: str | None = None
    image_size: int = 224
    camera: str = "view_1"
    success_threshold: str = "modem"
    max_episodes: int | None = None
    frame_step: int = 2  # minari only: env steps per agent step
    vcodec: str = "libsvtav1"


def clean_env_state(task: str, state: dict) -> dict:
    """The subset of a get_env_state() dict that gymnasium-robotics 1.4.2's set_env_state accepts, as float64."""
    missing = [k for k in ENV_STATE_KEYS[task] if k not in state]
    if missing:
        raise KeyError(f"{task} env_state lacks {missing}; it has {sorted(state)}.")
    return {k: np.asarray(state[k], dtype=np.float64).reshape(-1) for k in ENV_STATE_KEYS[task]}


class _Renderer:
    """Restores env_state dicts into a GoalImageAdroitEnv and renders them with our camera."""

    def __init__(self, cfg: ImportConfig):
        import lerobot_gcvrl  # noqa: F401  (MUJOCO_GL before mujoco)
        from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
        from lerobot_gcvrl.envs.camera import OffscreenCamera
        from lerobot_gcvrl.envs.tasks import SUCCESS_THRESHOLDS

        self.task = cfg.task
        self.env = GoalImageAdroitEnv(task=cfg.task, image_size=cfg.image_size, camera=cfg.camera,
                                      success_threshold=cfg.success_threshold)
        self.env.reset(seed=0)  # builds the inner env's episode bookkeeping; every state is then overwritten
        self.camera = OffscreenCamera(self.env.model, cfg.task, cfg.camera, cfg.image_size, cfg.image_size)
        self.threshold = SUCCESS_THRESHOLDS[cfg.success_threshold]

    def restore(self, state: dict) -> None:
        self.env.sim.set_env_state(clean_env_state(self.task, state))
        self.env.set_sim_state(self.env.get_sim_state())  # mj_forward, exactly as our own restores do

    def reset_state(self, like: dict) -> dict:
        """The reset state of an episode (initial qpos/qvel) with `like`'s randomised body."""
        sim = self.env.sim
        state = clean_env_state(self.task, like)
        state["qpos"], state["qvel"] = np.array(sim.init_qpos, float), np.array(sim.init_qvel, float)
        return state

    def frame(self) -> dict:
        return {"image": self.camera.render(self.env.data), "state": self.env.proprioception(),
                "sim_state": self.env.get_sim_state(),
                "success": self.env.spec_task.success(self.env.task_progress(), self.threshold)}

    def episode(self, states: list[dict], actions: np.ndarray, info: dict) -> Episode:
        """Episode from T+1 states (frame t before action t, the last one after the final action) and T actions."""
        if len(states) != len(actions) + 1:
            raise ValueError(f"Need one more state than actions, got {len(states)} states, {len(actions)} actions.")
        frames = []
        for s in states:
            self.restore(s)
            frames.append(self.frame())
        self.restore(states[0])
        goal = self.env.render_goal_state()
        success = np.array([f["success"] for f in frames[1:]], bool)
        return Episode(
            images=np.stack([f["image"] for f in frames[:-1]]), goal=goal,
            state=np.stack([f["state"] for f in frames[:-1]]).astype(np.float32),
            action=np.clip(np.asarray(actions, np.float32), -1.0, 1.0), reward=success.astype(np.float32) - 1.0,
            success=success, sim_state=np.stack([f["sim_state"] for f in frames[:-1]]), info=info,
        )

    def close(self):
        self.camera.close()
        self.env.close()


# ------------------------------------------------------------------------------------------------ MoDem
def _modem_qpos_slice(task: str, qpos: np.ndarray) -> np.ndarray:
    """The part of qpos that starts MoDem's `states` vector (door obs[:27] = qpos[1:28], others qpos[:-6])."""
    return qpos[1:-2] if task == "door" else qpos[:-6]


def _modem_states(task: str, demo: dict, renderer: _Renderer) -> list[dict]:
    infos, n = demo["infos"], len(demo["actions"])
    env_states = [dict(i["env_state"]) for i in infos]
    if len(env_states) == n + 1:
        return env_states
    if len(env_states) != n:
        raise ValueError(f"MoDem demo has {len(env_states)} infos for {n} actions; expected {n} or {n + 1}.")
    obs = np.asarray(demo.get("states", []), dtype=np.float64)
    if len(obs) >= 2:
        q0 = _modem_qpos_slice(task, np.asarray(env_states[0]["qpos"], float))
        k = len(q0)
        pre = np.allclose(q0, obs[0][:k], atol=1e-6)
        post = np.allclose(q0, obs[1][:k], atol=1e-6)
        if pre and not post:  # infos[i] is the state of frame i: the state after the last action is missing
            log.warning("MoDem infos align with frames; the last action's outcome uses the last state.")
            return env_states + [env_states[-1]]
    # One info per action, the state after it: frame 0 is the reset state.
    return [renderer.reset_state(env_states[0])] + env_states


def import_modem(cfg: ImportConfig, renderer: _Renderer) -> list[Episode]:
    import torch

    source = Path(cfg.source)
    files = sorted(source.glob("*.pt"), key=lambda p: (len(p.stem), p.stem)) if source.is_dir() else [source]
    if not files:
        raise FileNotFoundError(f"No MoDem .pt demo files in {source}.")
    episodes = []
    for path in files[: cfg.max_episodes]:
        # MoDem's files hold numpy arrays and python lists, which torch's weights_only loader refuses.
        demo = torch.load(path, map_location="cpu", weights_only=False)
        actions = np.asarray(demo["actions"], np.float32)
        states = _modem_states(cfg.task, demo, renderer)
        episodes.append(renderer.episode(states, actions, {"source": "modem", "file": path.name}))
    return episodes


# ------------------------------------------------------------------------------------------------ Minari
def _minari_state_group(ep):
    for key in ("infos/state", "state"):
        if key in ep:
            return ep[key]
    raise KeyError(f"No per-step state in {ep.name} (looked for infos/state and state).")


def import_minari(cfg: ImportConfig, renderer: _Renderer) -> list[Episode]:
    try:
        import h5py
    except ImportError as exc:  # pragma: no cover
        raise ImportError("The Minari importer needs h5py: pip install h5py") from exc

    episodes = []
    with h5py.File(cfg.source, "r") as f:
        names = sorted((k for k in f if k.startswith("episode_")), key=lambda k: int(k.split("_")[1]))
        if not names:
            raise ValueError(f"{cfg.source} holds no episode_<k> groups.")
        for name in names[: cfg.max_episodes]:
            ep = f[name]
            actions = np.asarray(ep["actions"])
            group = _minari_state_group(ep)
            columns = {k: np.asarray(group[k]) for k in group}
            n_states = len(next(iter(columns.values())))
            if n_states != len(actions) + 1:
                raise ValueError(f"{name}: {n_states} states for {len(actions)} actions; expected one more.")
            idx = np.arange(0, n_states, cfg.frame_step)  # a remainder of < frame_step env steps is dropped
            if len(idx) < 2:
                raise ValueError(f"{name} is shorter than one agent step.")
            states = [{k: v[i] for k, v in columns.items()} for i in idx]
            acts = actions[idx[:-1]]
            episodes.append(renderer.episode(states, acts, {"source": "minari", "episode": name}))
    return episodes


IMPORTERS = {"modem": import_modem, "minari": import_minari}


def import_demos(cfg: ImportConfig) -> Path:
    """Convert demo files to a LeRobotDataset at `cfg.root`; returns the path."""
    if cfg.format not in IMPORTERS:
        raise ValueError(f"Unknown format {cfg.format!r}; choose one of {sorted(IMPORTERS)}.")
    if cfg.task not in ENV_STATE_KEYS:
        raise ValueError(f"Unknown task {cfg.task!r}; choose one of {sorted(ENV_STATE_KEYS)}.")
    if cfg.frame_step < 1:
        raise ValueError("frame_step must be >= 1.")
    renderer = _Renderer(cfg)
    try:
        episodes = IMPORTERS[cfg.format](cfg, renderer)
        fps = FPS if cfg.format == "modem" else int(round(100 / cfg.frame_step))
        metadata = {
            "task": cfg.task, "source": cfg.format, "import_source": str(cfg.source), "fps": fps,
            "image_size": cfg.image_size, "camera": cfg.camera, "success_threshold": cfg.success_threshold,
            "episode_length": max(len(e) for e in episodes), "sim_state_layout": renderer.env.sim_state_layout,
            "task_description": renderer.env.task_description,
        }
        repo_id = cfg.repo_id or default_repo_id(cfg.task) + f"_{cfg.format}"
        return write_dataset(episodes, cfg.root, repo_id, renderer.env.task_description, metadata,
                             vcodec=cfg.vcodec, fps=fps)
    finally:
        renderer.close()

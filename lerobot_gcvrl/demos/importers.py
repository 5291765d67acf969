"""Import other people's Adroit demonstrations into our LeRobotDataset layout, re-rendering every frame.

Both formats store the simulator state per step as gymnasium-robotics `get_env_state()` dicts
(door {qpos, qvel, door_body_pos}, hammer {qpos, qvel, board_pos, target_pos}, pen {qpos, qvel, desired_orien}).
Each is restored with the env's own `set_env_state` after dropping the keys gymnasium-robotics 1.4.2 refuses (its
Dict check wants the exact key set: hammer's `target_pos` must go), then the frame is rendered with our camera.
Rewards and success flags are recomputed from the restored states with the env's success test.

- MoDem (`--format modem`): a folder of torch `.pt` dicts (frames, states, actions, rewards, infos) recorded at
  action repeat 2, as MoDem releases them. They are loaded with torch's weights-only unpickler allowing numeric numpy
  arrays and nothing else (a file needing any other class or function is refused before it runs). MoDem's mj_envs
  v0 step records `env_state` *before* simulating and its wrapper steps twice per agent step, returning the second
  step's info: `infos[t]['env_state']` is the state after the first physics sub-step of action t. Frame t+1 is made
  by restoring it and simulating the second sub-step with a_t, and checked against the file's own `states` (the
  v0 observation of every frame); a file that fails the check is refused (`modem_alignment='warn'` imports it
  anyway, loudly). Frame 0 is the env's reset pose with the episode's randomised body, with the joint angles of
  `states[0]` where they differ (with a warning).
- Minari D4RL (`--format minari`): an hdf5 file (`main_data.hdf5`) with groups `episode_<k>` holding `actions`
  and the per-step state under `infos/state/<key>` (or `state/<key>`), one row per observation. These were recorded
  at action repeat 1; `frame_step` (default 2) keeps every 2nd state and the first action of each pair so the
  result runs at our 50 Hz control rate (an approximation: the second action of each pair is dropped).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_gcvrl.demos.episodes import write_dataset
from lerobot_gcvrl.demos.features import FPS, default_repo_id
from lerobot_gcvrl.envs.rollout import Episode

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
    modem_alignment: str = "check"  # modem only: "check" refuses files failing the alignment check, "warn" imports
    modem_tolerance: float = 1e-3  # modem only: max position error (rad / m) of the alignment check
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

    def observation(self) -> np.ndarray:
        """The inner env's (mj_envs v0 layout) observation of the current state."""
        return np.asarray(self.env.sim._get_obs(), dtype=np.float64)

    def step_inner(self, action: np.ndarray) -> np.ndarray:
        """One inner env step (one physics sub-step of an agent step: frame_skip 5); its observation, computed
        right after mj_step as mj_envs v0 computes it."""
        obs, *_ = self.env.sim.step(action)
        return np.asarray(obs, dtype=np.float64)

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
            frames=np.stack([f["image"] for f in frames[:-1]]), goal=goal,
            states=np.stack([f["state"] for f in frames[:-1]]).astype(np.float32),
            actions=np.clip(np.asarray(actions, np.float32), -1.0, 1.0),
            sparse_rewards=success.astype(np.float32) - 1.0, successes=success,
            sim_states=np.stack([f["sim_state"] for f in frames[:-1]]), info=info,
        )

    def close(self):
        self.camera.close()
        self.env.close()


# ------------------------------------------------------------------------------------------------ MoDem
class UnsafeDemoFileError(ValueError):
    """A demo file needs more than plain data (numpy arrays, lists, dicts, numbers, strings) to load."""


class ModemAlignmentError(ValueError):
    """A MoDem file's env_states do not reproduce its own per-frame observations as MoDem records them."""


# Module paths numpy's array/scalar reconstructors are pickled under: numpy 1.x (MoDem's files) and numpy 2.x.
_NUMPY_CORE_MODULES = ("numpy.core.multiarray", "numpy._core.multiarray")
# dtypes a demo array may have; object, string and void arrays are refused.
_NUMPY_DTYPES = (np.bool_, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64,
                 np.float16, np.float32, np.float64)


def _numpy_safe_globals() -> list:
    """Exactly what unpickling numeric numpy arrays and scalars needs: the array and scalar reconstructors (under
    numpy 1.x's and 2.x's module names), ndarray, dtype and the numeric dtype classes."""
    try:
        from numpy._core import multiarray
    except ImportError:  # numpy < 2
        from numpy.core import multiarray
    out: list = [np.ndarray, np.dtype, *(type(np.dtype(t)) for t in _NUMPY_DTYPES)]
    for module in _NUMPY_CORE_MODULES:
        out += [(multiarray._reconstruct, f"{module}._reconstruct"), (multiarray.scalar, f"{module}.scalar")]
    return out


def _allowed_global_names() -> set[str]:
    names = set()
    for g in _numpy_safe_globals():
        names.add(g[1] if isinstance(g, tuple) else f"{g.__module__}.{g.__qualname__}")
    return names


def load_modem_file(path) -> dict:
    """Load a MoDem .pt demo with torch's weights-only unpickler, allowing numpy's numeric arrays and nothing else.

    A file that needs any other class or function (which an ordinary pickle would import and call) is refused with
    UnsafeDemoFileError before any of it runs.
    """
    import pickle

    import torch

    if not hasattr(torch.serialization, "safe_globals"):
        raise RuntimeError("Loading MoDem demos safely needs torch >= 2.5 (torch.serialization.safe_globals).")
    path = Path(path)
    try:
        with torch.serialization.safe_globals(_numpy_safe_globals()):
            demo = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        try:
            needed = torch.serialization.get_unsafe_globals_in_checkpoint(path)  # scans the pickle, runs nothing
        except Exception as exc:  # noqa: BLE001 - no pickle to scan: not a torch file at all
            raise ValueError(f"{path} is not a readable torch .pt file ({type(exc).__name__}: {exc}).") from None
        refused = sorted(set(needed) - _allowed_global_names())
        if not refused:  # every global is allowed, but an object of another type was to be built (e.g. a dtype)
            built = re.search(r"but got (<class '[^']+'>)", str(err))
            refused = [f"{built.group(1) if built else 'a type'} (only numeric numpy arrays are allowed)"]
        raise UnsafeDemoFileError(
            f"Refused to load {path}: it needs {', '.join(refused)}, which a MoDem demo file does not contain. "
            "Only dicts, lists, numbers, strings and numeric numpy arrays are loaded; anything else could run code "
            "when unpickled. Re-save the demo as plain data (numpy arrays in dicts and lists)."
        ) from None
    except (RuntimeError, EOFError, OSError) as exc:
        raise ValueError(f"{path} is not a readable torch .pt file: {exc}") from None
    if not isinstance(demo, dict) or not {"actions", "infos"} <= set(demo):
        keys = sorted(demo) if isinstance(demo, dict) else type(demo).__name__
        raise ValueError(f"{path} is not a MoDem demo: expected a dict with 'actions', 'infos' and 'states', "
                         f"got {keys}.")
    return demo


def _modem_position_columns(task: str) -> np.ndarray:
    """Columns of an mj_envs v0 observation that are positions (joint angles, object position/orientation).

    Velocities and contact sensors are left out: they differ most between MuJoCo versions and add nothing to the
    alignment test. door: qpos[1:] (arm, hand, latch, hinge); hammer: qpos[:27] and the hammer's position; pen:
    qpos[:24], the pen's position and axis.
    """
    cols = {"door": np.arange(29), "hammer": np.r_[0:27, 36:39], "pen": np.r_[0:27, 33:36]}
    return cols[task]


def _modem_check_alignment(residual: np.ndarray, alternatives: dict[str, np.ndarray], cfg: ImportConfig,
                           name: str) -> None:
    worst = float(residual.max())
    if worst <= cfg.modem_tolerance:
        log.info("%s: MoDem alignment verified (max position error %.2e over %d frames).", name, worst,
                 len(residual))
        return
    alt = "; ".join(f"{k}: max {v.max():.2e}, median {np.median(v):.2e}" for k, v in alternatives.items())
    msg = (f"{name}: the MoDem alignment check failed. Restoring infos[t]['env_state'] (MoDem records it after the "
           "first of the 2 physics sub-steps of action t) and simulating the second sub-step does not reproduce "
           f"the file's own states[t+1]: max position error {worst:.2e} at agent step {int(residual.argmax())}, "
           f"median {np.median(residual):.2e} (tolerance {cfg.modem_tolerance:g}). For comparison, {alt}. The "
           "file was recorded another way or with a different simulator.")
    if cfg.modem_alignment == "warn":
        log.warning("%s Importing with MoDem's alignment anyway (modem_alignment='warn'): frames and success "
                    "flags may be off by a sub-step.", msg)
        return
    raise ModemAlignmentError(msg + " Pass --modem-alignment warn (ImportConfig.modem_alignment='warn') to import "
                              "it with MoDem's alignment anyway, or --modem-tolerance to loosen the check.")


def _modem_frame0(task: str, first: dict, obs0: np.ndarray | None, renderer: _Renderer, tolerance: float,
                  name: str) -> dict:
    """Frame 0: the env's reset pose (initial qpos/qvel) with the episode's randomised body; where the file's reset
    observation shows other joint angles, those are used (velocities stay at the reset's)."""
    state = renderer.reset_state(first)
    if obs0 is None:
        return state
    cols = _modem_position_columns(task)
    renderer.restore(state)
    before = np.abs(renderer.observation()[cols] - obs0[cols])
    if before.max() <= tolerance:
        return state
    qpos = state["qpos"]
    if task == "door":
        qpos[1:] = np.r_[obs0[:27], obs0[28], obs0[27]]  # obs: qpos[1:-2], latch (qpos[-1]), hinge (qpos[-2])
    else:
        k = 27 if task == "hammer" else 24
        qpos[:k] = obs0[:k]
    renderer.restore(state)
    after = np.abs(renderer.observation()[cols] - obs0[cols])
    log.warning("%s: frame 0 is not the env's reset pose (max difference %.3g in observation column %d); used the "
                "file's joint angles from states[0] with zero velocities (remaining difference %.2e).", name,
                before.max(), int(cols[before.argmax()]), after.max())
    return state


def _modem_states(task: str, demo: dict, renderer: _Renderer, cfg: ImportConfig, name: str = "demo") -> list[dict]:
    """The T+1 frame states of a MoDem demo: frame 0 and the state after each of its T actions.

    MoDem's mj_envs v0 step records `env_state = get_env_state()` *before* simulating, and its Adroit wrapper calls
    step twice per agent step (action repeat 2) and returns the second call's info. So infos[t]['env_state'] is the
    state after the first physics sub-step of action t: restoring it and simulating the second sub-step with a_t
    gives frame t+1. That is checked against the file's own `states` (mj_envs v0 observations, one per frame).
    """
    infos, actions = demo["infos"], np.asarray(demo["actions"], np.float64)
    n = len(actions)
    if len(infos) != n:
        raise ValueError(f"{name}: {len(infos)} infos for {n} actions; MoDem files hold one info per action.")
    if n == 0:
        raise ValueError(f"{name} holds no actions.")
    mid = [clean_env_state(task, i["env_state"]) for i in infos]
    obs = demo.get("states")
    obs = None if obs is None else np.asarray(obs, dtype=np.float64)
    if obs is not None and (obs.ndim != 2 or len(obs) != n + 1):
        shape = obs.shape
        obs = None
        problem = f"`states` has shape {shape}; expected one observation per frame ({n + 1} rows)"
    else:
        problem = "it has no `states` (per-frame observations)"
    if obs is None:
        if cfg.modem_alignment != "warn":
            raise ModemAlignmentError(f"{name}: cannot verify the MoDem alignment: {problem}. Pass --modem-alignment "
                                      "warn to import it unverified.")
        log.warning("%s: %s; importing with MoDem's alignment unverified.", name, problem)

    states = [_modem_frame0(task, mid[0], None if obs is None else obs[0], renderer, cfg.modem_tolerance, name)]
    simulated = []
    for t in range(n):
        renderer.restore(mid[t])
        simulated.append(renderer.step_inner(np.clip(actions[t], -1.0, 1.0)))  # the second sub-step
        states.append(renderer.env.sim.get_env_state())
    if obs is not None:
        cols = _modem_position_columns(task)
        residual = np.abs(np.stack(simulated)[:, cols] - obs[1:, cols]).max(axis=1)
        alternatives = {
            "infos[t] taken as the state after action t": _obs_residual(task, mid, obs[1:], renderer, cols),
            "infos[t] taken as frame t": _obs_residual(task, mid, obs[:-1], renderer, cols),
        }
        _modem_check_alignment(residual, alternatives, cfg, name)
    return states


def _obs_residual(task, env_states, obs, renderer, cols) -> np.ndarray:
    out = []
    for s, o in zip(env_states, obs):
        renderer.restore(s)
        out.append(np.abs(renderer.observation()[cols] - o[cols]).max())
    return np.array(out)


def import_modem(cfg: ImportConfig, renderer: _Renderer) -> list[Episode]:
    source = Path(cfg.source)
    files = sorted(source.glob("*.pt"), key=lambda p: (len(p.stem), p.stem)) if source.is_dir() else [source]
    if not files:
        raise FileNotFoundError(f"No MoDem .pt demo files in {source}.")
    episodes = []
    for path in files[: cfg.max_episodes]:
        demo = load_modem_file(path)
        actions = np.asarray(demo["actions"], np.float32)
        states = _modem_states(cfg.task, demo, renderer, cfg, name=path.name)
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
    if cfg.modem_alignment not in ("check", "warn"):
        raise ValueError(f"modem_alignment must be 'check' or 'warn', got {cfg.modem_alignment!r}.")
    if not cfg.modem_tolerance > 0:
        raise ValueError(f"modem_tolerance must be > 0, got {cfg.modem_tolerance!r}.")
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

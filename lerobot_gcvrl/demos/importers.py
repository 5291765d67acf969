"""Import other people's Adroit demonstrations into our LeRobotDataset layout, re-rendering every frame.

Both formats store the simulator state per step as gymnasium-robotics `get_env_state()` dicts
(door {qpos, qvel, door_body_pos}, hammer {qpos, qvel, board_pos, target_pos}, pen {qpos, qvel, desired_orien}).
Each is restored with the env's own `set_env_state` after dropping the keys gymnasium-robotics 1.4.2 refuses (its
Dict check wants the exact key set: hammer's `target_pos` must go), then the frame is rendered with our camera.
Minari's rewards and success flags are recomputed from the restored states with the env's success test.

- MoDem (`--format modem`): a folder of torch `.pt` dicts (frames, states, actions, rewards, infos) recorded at
  action repeat 2, as MoDem releases them. They are loaded with torch's weights-only unpickler allowing numeric numpy
  arrays and nothing else (a file needing any other class or function is refused before it runs). MoDem's mj_envs
  v0 step records `env_state` *before* simulating and its wrapper steps twice per agent step, returning the second
  step's info: `infos[t]['env_state']` is the state after the first physics sub-step of action t. Frame t+1 is made
  by restoring it and simulating the second sub-step with a_t. The re-simulation is checked against the file's own
  record (`ModemChecks`: the alignment of every frame's positions, the object's state at the first success and at
  the end, the success flags), with tolerances measured on MoDem's 15 released files; a file that fails is refused
  (`modem_alignment='warn'` imports it anyway, loudly). Success flags and sparse rewards are the file's own
  `goal_achieved`, as MoDem trains on them. Frame 0 is the env's reset pose with the episode's randomised body, with
  the joint angles of `states[0]` where they differ (with a warning).
- Minari D4RL (`--format minari`): an hdf5 file (`main_data.hdf5`) with groups `episode_<k>` holding `actions`
  and the per-step state under `infos/state/<key>` (or `state/<key>`), one row per observation. These were recorded
  at action repeat 1; `frame_step` (default 2) keeps every 2nd state and the first action of each pair so the
  result runs at our 50 Hz control rate (an approximation: the second action of each pair is dropped).
"""

from __future__ import annotations

import logging
import pickle
import pickletools
import re
import warnings
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

try:
    from numpy._core import multiarray
except ImportError:  # numpy < 2
    from numpy.core import multiarray

from lerobot_gcvrl.demos.episodes import write_dataset
from lerobot_gcvrl.demos.features import FPS, default_repo_id
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.envs.camera import OffscreenCamera
from lerobot_gcvrl.envs.rollout import Episode
from lerobot_gcvrl.envs.tasks import SUCCESS_THRESHOLDS
from lerobot_gcvrl.errors import GCVRLInputError, ModemAlignmentError, UnsafeDemoFileError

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
    modem_alignment: str = "check"  # modem only: "check" refuses files failing ModemChecks, "warn" imports them
    modem_median_tolerance: float = 1e-2  # modem only: ModemChecks.median_position
    modem_object_tolerance: float = 2e-2  # modem only: ModemChecks.object_state
    modem_success_steps: int = 2  # modem only: ModemChecks.success_steps

    def modem_checks(self) -> "ModemChecks":
        return ModemChecks(self.modem_median_tolerance, self.modem_object_tolerance, self.modem_success_steps)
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

    def episode(self, states: list[dict], actions: np.ndarray, info: dict,
                successes: np.ndarray | None = None) -> Episode:
        """Episode from T+1 states (frame t before action t, the last one after the final action) and T actions;
        success after each action from the restored states unless the file's own flags are given."""
        if len(states) != len(actions) + 1:
            raise ValueError(f"Need one more state than actions, got {len(states)} states, {len(actions)} actions.")
        frames = []
        for s in states:
            self.restore(s)
            frames.append(self.frame())
        self.restore(states[0])
        info = {**info, "initial_progress": {k: round(float(v), 4) for k, v in self.env.task_progress().items()}}
        goal = self.env.render_goal_state()
        success = (np.array([f["success"] for f in frames[1:]], bool) if successes is None
                   else np.asarray(successes, bool))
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
@dataclass(frozen=True)
class ModemChecks:
    """What re-simulating a MoDem file must reproduce of the file's own record, and how closely.

    Measured on MoDem's 15 released files (5 per task, MuJoCo 3 here vs mujoco-py then; 2026-12-21): the median over
    agent steps of the largest position error is 1.1-4.5e-3 (the two wrong alignments give >= 2.0e-2); the object's
    state (door latch and hinge, hammer and nail position, pen position and axis) differs by at most 4.2e-3 at the
    first recorded success and 3.5e-4 at the end; the success flags differ at no step in 12 files and at one step in
    3, each at a threshold (hammer nail distance 0.01993 vs 0.02, pen axis dot 0.9501 vs 0.95).
    """

    median_position: float = 1e-2  # rad / m: the median over agent steps of the largest position error
    object_state: float = 2e-2  # rad / m / unit axis: object state at the first recorded success and at the end
    success_steps: int = 2  # agent steps whose re-simulated success flag may differ from the recorded one

    def __post_init__(self):
        if not (self.median_position > 0 and self.object_state > 0 and self.success_steps >= 0):
            raise ValueError(f"MoDem tolerances must be > 0 (success steps >= 0), got {self}.")


# Module paths numpy's array/scalar reconstructors are pickled under: numpy 1.x (MoDem's files) and numpy 2.x.
_NUMPY_CORE_MODULES = ("numpy.core.multiarray", "numpy._core.multiarray")
# dtypes a demo array may have; object, string and void arrays are refused.
_NUMPY_DTYPES = (np.bool_, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64,
                 np.float16, np.float32, np.float64)


def _numpy_safe_globals() -> list:
    """Exactly what unpickling numeric numpy arrays and scalars needs: the array and scalar reconstructors (under
    numpy 1.x's and 2.x's module names), ndarray, dtype and the numeric dtype classes."""
    out: list = [np.ndarray, np.dtype, *(type(np.dtype(t)) for t in _NUMPY_DTYPES)]
    for module in _NUMPY_CORE_MODULES:
        out += [(multiarray._reconstruct, f"{module}._reconstruct"), (multiarray.scalar, f"{module}.scalar")]
    return out


def _allowed_global_names() -> set[str]:
    names = set()
    for g in _numpy_safe_globals():
        names.add(g[1] if isinstance(g, tuple) else f"{g.__module__}.{g.__qualname__}")
    return names


def _pickle_globals(path: Path) -> list[str]:
    """The globals a plain (non-zip) pickle file would import, read from its opcodes without running any of it.

    STACK_GLOBAL (protocol >= 4) takes module and name from the stack, often fetched from the memo, so the last
    pushed values and the memo are followed (other pushes count as non-strings)."""
    names, pushed, memo = [], [], {}
    with open(path, "rb") as f:
        while f.peek(1):  # a legacy torch file is several pickles in a row
            for op, arg, _ in pickletools.genops(f):
                if op.name == "GLOBAL":
                    names.append(arg.replace(" ", "."))
                elif op.name == "STACK_GLOBAL":
                    names.append(f"{pushed[-2] if len(pushed) > 1 else '?'}.{pushed[-1] if pushed else '?'}")
                elif op.name == "MEMOIZE":
                    memo[len(memo)] = pushed[-1] if pushed else None
                elif op.name in ("PUT", "BINPUT", "LONG_BINPUT"):
                    memo[arg] = pushed[-1] if pushed else None
                elif op.name in ("GET", "BINGET", "LONG_BINGET"):
                    pushed.append(memo.get(arg))
                else:
                    pushed.append(arg if isinstance(arg, str) else None)
    return names


def _unsafe_globals(path: Path) -> list[str]:
    """Globals the file needs (zip torch files through torch's scanner, plain pickles through their opcodes);
    ValueError when it is neither."""
    try:
        return torch.serialization.get_unsafe_globals_in_checkpoint(path)  # scans the pickle, runs nothing
    except Exception:  # noqa: BLE001 - not a zip torch file: maybe a plain pickle
        pass
    try:
        return _pickle_globals(path)
    except Exception as exc:  # noqa: BLE001 - no pickle to scan
        raise ValueError(f"{path} is not a readable torch .pt file ({type(exc).__name__}: {exc}).") from None


class _PlainDataUnpickler:
    """pickle.Unpickler for plain (non-torch) pickle files: only the numeric-numpy globals resolve, everything else
    is refused before it is imported (torch's weights-only unpickler rejects pickle protocol >= 4 outright)."""

    @staticmethod
    def load(path: Path):
        allowed = {}
        for g in _numpy_safe_globals():
            obj, name = g if isinstance(g, tuple) else (g, f"{g.__module__}.{g.__qualname__}")
            allowed[name] = obj

        class Restricted(pickle.Unpickler):
            def find_class(self, module, name):
                if f"{module}.{name}" not in allowed:
                    raise pickle.UnpicklingError(f"refused global {module}.{name}")
                return allowed[f"{module}.{name}"]

        with open(path, "rb") as f:
            return Restricted(f).load()


def _non_numeric_arrays(obj, where: str = "") -> list[str]:
    """Paths of arrays in a loaded demo whose dtype is not numeric (object, string, void)."""
    if isinstance(obj, np.ndarray):
        return [] if obj.dtype.kind in "biuf" else [f"{where or '.'} ({obj.dtype})"]
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in _non_numeric_arrays(v, f"{where}[{k!r}]")]
    if isinstance(obj, (list, tuple)):
        return [p for i, v in enumerate(obj) for p in _non_numeric_arrays(v, f"{where}[{i}]")]
    return []


def _load_plain_data(path: Path, err: Exception):
    """torch.load refused the file: name what it needs beyond plain data, or (a plain pickle that needs nothing
    else) load it with _PlainDataUnpickler."""
    refused = sorted(set(_unsafe_globals(path)) - _allowed_global_names())
    if not refused and not zipfile.is_zipfile(path):
        demo = _PlainDataUnpickler.load(path)
        refused = _non_numeric_arrays(demo)
        if not refused:
            return demo
    if not refused:  # every global is allowed, but an object of another type was to be built (e.g. a dtype)
        built = re.search(r"but got (<class '[^']+'>)", str(err))
        refused = [f"{built.group(1) if built else 'a type'} (only numeric numpy arrays are allowed)"]
    raise UnsafeDemoFileError(
        f"Refused to load {path}: it needs {', '.join(refused)}, which a MoDem demo file does not contain. "
        "Only dicts, lists, numbers, strings and numeric numpy arrays are loaded; anything else could run code "
        "when unpickled. Re-save the demo as plain data (numpy arrays in dicts and lists)."
    ) from None


def load_modem_file(path) -> dict:
    """Load a MoDem .pt demo with torch's weights-only unpickler, allowing numpy's numeric arrays and nothing else.

    A file that needs any other class or function (which an ordinary pickle would import and call) is refused with
    UnsafeDemoFileError before any of it runs, whether a torch file or a plain pickle.
    """
    if not hasattr(torch.serialization, "safe_globals"):
        raise RuntimeError("Loading MoDem demos safely needs torch >= 2.5 (torch.serialization.safe_globals).")
    path = Path(path)
    if not path.is_file():
        raise GCVRLInputError(f"{path} is not a file (a MoDem demo .pt file or a folder of them was expected).")
    try:
        with torch.serialization.safe_globals(_numpy_safe_globals()), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Detected pickle protocol")  # handled by _load_plain_data
            demo = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        demo = _load_plain_data(path, err)
    except (RuntimeError, EOFError, OSError) as exc:
        raise GCVRLInputError(f"{path} is not a readable torch .pt file: {exc}") from None
    if not isinstance(demo, dict) or not {"actions", "infos"} <= set(demo):
        keys = sorted(demo) if isinstance(demo, dict) else type(demo).__name__
        raise GCVRLInputError(f"{path} is not a MoDem demo: expected a dict with 'actions', 'infos' and 'states', "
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


# Columns of an mj_envs v0 observation holding the object's state, the thing success is measured on: door latch
# and hinge; hammer position and nail position; pen position and axis.
_MODEM_OBJECT_COLUMNS = {"door": np.r_[27:29], "hammer": np.r_[36:39, 42:45], "pen": np.r_[24:27, 33:36]}
# Frame 0 counts as the env's reset pose when its positions are this close to the file's reset observation.
_FRAME0_TOLERANCE = 1e-3


@dataclass
class ModemComparison:
    """The re-simulation of one MoDem file against its own record (what ModemChecks judges)."""

    position_error: np.ndarray  # (T,) largest position error after each action
    object_error_first_success: float | None  # None: the file never records a success
    object_error_end: float
    recorded_success: np.ndarray  # (T,) the file's goal_achieved after each action
    resimulated_success: np.ndarray  # (T,) our success test on the re-simulated states

    def problems(self, checks: ModemChecks) -> list[str]:
        """What fails `checks`, in words (empty: the file passes)."""
        out = []
        median = float(np.median(self.position_error))
        if median > checks.median_position:
            out.append(f"median position error {median:.2e} > {checks.median_position:g} (max "
                       f"{self.position_error.max():.2e} at agent step {int(self.position_error.argmax())})")
        for where, err in (("first recorded success", self.object_error_first_success), ("end", self.object_error_end)):
            if err is not None and err > checks.object_state:
                out.append(f"object state error {err:.2e} at the {where} > {checks.object_state:g}")
        differ = np.flatnonzero(self.recorded_success != self.resimulated_success)
        if len(differ) > checks.success_steps or self.recorded_success.any() != self.resimulated_success.any():
            out.append(f"success flags differ at {len(differ)} agent step(s) (first at {int(differ[0])}; recorded "
                       f"episode success {bool(self.recorded_success.any())}, re-simulated "
                       f"{bool(self.resimulated_success.any())}; {checks.success_steps} allowed)")
        return out

    def summary(self) -> dict:
        """The numbers a dataset card shows per episode."""
        hits = np.flatnonzero(self.resimulated_success)
        return {"position_error_median": float(np.median(self.position_error)),
                "position_error_max": float(self.position_error.max()),
                "object_error_first_success": self.object_error_first_success,
                "object_error_end": self.object_error_end,
                "success_steps_differing": int((self.recorded_success != self.resimulated_success).sum()),
                "first_success_resimulated": int(hits[0]) + 1 if len(hits) else None}


def _modem_frame0(task: str, first: dict, obs0: np.ndarray | None, renderer: _Renderer, name: str) -> dict:
    """Frame 0: the env's reset pose (initial qpos/qvel) with the episode's randomised body; where the file's reset
    observation shows other joint angles, those are used (velocities stay at the reset's)."""
    state = renderer.reset_state(first)
    if obs0 is None:
        return state
    cols = _modem_position_columns(task)
    renderer.restore(state)
    before = np.abs(renderer.observation()[cols] - obs0[cols])
    if before.max() <= _FRAME0_TOLERANCE:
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


def _modem_observations(demo: dict, n: int, cfg: ImportConfig, name: str) -> np.ndarray | None:
    """The file's per-frame observations (`states`), or None (refused unless modem_alignment='warn')."""
    obs = demo.get("states")
    obs = None if obs is None else np.asarray(obs, dtype=np.float64)
    if obs is not None and obs.ndim == 2 and len(obs) == n + 1:
        return obs
    problem = ("it has no `states` (per-frame observations)" if obs is None else
               f"`states` has shape {obs.shape}; expected one observation per frame ({n + 1} rows)")
    if cfg.modem_alignment != "warn":
        raise ModemAlignmentError(f"{name}: cannot verify the MoDem alignment: {problem}. Pass --modem-alignment "
                                  "warn to import it unverified.")
    log.warning("%s: %s; importing with MoDem's alignment unverified.", name, problem)
    return None


def recorded_success(demo: dict, name: str = "demo") -> np.ndarray | None:
    """The file's own success flag after each action (infos[t]['goal_achieved']), None if it records none."""
    flags = [i.get("goal_achieved") for i in demo["infos"]]
    if any(f is None for f in flags):
        return None
    try:
        return np.array([bool(np.asarray(f).reshape(-1)[0]) for f in flags])
    except (TypeError, ValueError, IndexError) as exc:
        raise GCVRLInputError(f"{name}: infos[t]['goal_achieved'] is not a flag per step ({exc}).") from None


def _modem_states(task: str, demo: dict, renderer: _Renderer, cfg: ImportConfig,
                  name: str = "demo") -> tuple[list[dict], np.ndarray | None, dict]:
    """The T+1 frame states of a MoDem demo (frame 0 and the state after each of its T actions), the file's
    recorded success flags (None if it records none) and the check's numbers (ModemComparison.summary; {} unchecked).

    MoDem's mj_envs v0 step records `env_state = get_env_state()` *before* simulating, and its Adroit wrapper calls
    step twice per agent step (action repeat 2) and returns the second call's info. So infos[t]['env_state'] is the
    state after the first physics sub-step of action t: restoring it and simulating the second sub-step with a_t
    gives frame t+1. That is checked against the file's own record (`_modem_check`).
    """
    infos, actions = demo["infos"], np.asarray(demo["actions"], np.float64)
    n = len(actions)
    if len(infos) != n:
        raise GCVRLInputError(f"{name}: {len(infos)} infos for {n} actions; MoDem files hold one info per action.")
    if n == 0:
        raise GCVRLInputError(f"{name} holds no actions.")
    mid = [clean_env_state(task, i["env_state"]) for i in infos]
    obs = _modem_observations(demo, n, cfg, name)
    states = [_modem_frame0(task, mid[0], None if obs is None else obs[0], renderer, name)]
    simulated = []
    for t in range(n):
        renderer.restore(mid[t])
        simulated.append(renderer.step_inner(np.clip(actions[t], -1.0, 1.0)))  # the second sub-step
        states.append(renderer.env.sim.get_env_state())
    recorded = recorded_success(demo, name)
    if recorded is None:
        log.warning("%s records no goal_achieved: success flags come from the re-simulation.", name)
    if obs is None:
        return states, recorded, {}
    comparison = compare_modem(task, np.stack(simulated), obs, states[1:], recorded, renderer)
    _modem_check(comparison, cfg, name)
    return states, recorded, comparison.summary()


def compare_modem(task: str, simulated: np.ndarray, obs: np.ndarray, states: list[dict],
                  recorded: np.ndarray | None, renderer: _Renderer) -> ModemComparison:
    """Re-simulated observations after each action (`simulated`) and states against the file's observations."""
    cols, obj = _modem_position_columns(task), _MODEM_OBJECT_COLUMNS[task]
    success = []
    for s in states:
        renderer.restore(s)
        success.append(renderer.env.spec_task.success(renderer.env.task_progress(), renderer.threshold))
    success = np.array(success, bool)
    recorded = success if recorded is None else recorded
    object_error = np.abs(simulated[:, obj] - obs[1:, obj]).max(axis=1)
    first = int(np.argmax(recorded)) if recorded.any() else None
    return ModemComparison(
        position_error=np.abs(simulated[:, cols] - obs[1:, cols]).max(axis=1),
        object_error_first_success=None if first is None else float(object_error[first]),
        object_error_end=float(object_error[-1]), recorded_success=recorded, resimulated_success=success)


def _modem_check(comparison: ModemComparison, cfg: ImportConfig, name: str) -> None:
    problems = comparison.problems(cfg.modem_checks())
    numbers = comparison.summary()
    if not problems:
        log.info("%s: MoDem record reproduced (median position error %.2e, object error %.2e at the end, %d "
                 "success flag(s) differing).", name, numbers["position_error_median"], numbers["object_error_end"],
                 numbers["success_steps_differing"])
        return
    msg = (f"{name}: re-simulating the file does not reproduce its own record: {'; '.join(problems)}. (Restoring "
           "infos[t]['env_state'], which MoDem records after the first of the 2 physics sub-steps of action t, and "
           "simulating the second sub-step should give the file's states[t+1].) The file was recorded another way "
           "or with a different simulator.")
    if cfg.modem_alignment == "warn":
        log.warning("%s Importing it anyway (modem_alignment='warn').", msg)
        return
    raise ModemAlignmentError(msg + " Pass --modem-alignment warn to import it anyway, or loosen "
                              "--modem-median-tolerance / --modem-object-tolerance / --modem-success-steps.")


def import_modem(cfg: ImportConfig, renderer: _Renderer) -> list[Episode]:
    source = Path(cfg.source)
    if not source.exists():
        raise GCVRLInputError(f"{source} does not exist (a folder of MoDem .pt files, or one file, was expected).")
    files = sorted(source.glob("*.pt"), key=lambda p: (len(p.stem), p.stem)) if source.is_dir() else [source]
    if not files:
        raise GCVRLInputError(f"No MoDem .pt demo files in {source}.")
    episodes = []
    for path in files[: cfg.max_episodes]:
        demo = load_modem_file(path)
        actions = np.asarray(demo["actions"], np.float32)
        states, recorded, checked = _modem_states(cfg.task, demo, renderer, cfg, name=path.name)
        info = {"source": "modem", "file": path.name, "modem_check": checked}
        episodes.append(renderer.episode(states, actions, info, successes=recorded))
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
        raise GCVRLInputError(f"Unknown format {cfg.format!r}; choose one of {sorted(IMPORTERS)}.")
    if cfg.task not in ENV_STATE_KEYS:
        raise GCVRLInputError(f"Unknown task {cfg.task!r}; choose one of {sorted(ENV_STATE_KEYS)}.")
    if cfg.frame_step < 1:
        raise GCVRLInputError(f"frame_step must be >= 1, got {cfg.frame_step}.")
    if cfg.modem_alignment not in ("check", "warn"):
        raise GCVRLInputError(f"modem_alignment must be 'check' or 'warn', got {cfg.modem_alignment!r}.")
    try:
        cfg.modem_checks()
    except ValueError as exc:
        raise GCVRLInputError(str(exc)) from None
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
        if cfg.format == "modem":
            metadata.update(license="mit", modem_checks=asdict(cfg.modem_checks()))
        repo_id = cfg.repo_id or default_repo_id(cfg.task) + f"_{cfg.format}"
        return write_dataset(episodes, cfg.root, repo_id, renderer.env.task_description, metadata,
                             vcodec=cfg.vcodec, fps=fps)
    finally:
        renderer.close()

"""Goal-image Adroit env: gymnasium-robotics' AdroitHand{Door,Hammer,Pen}-v1 seen through a camera, with a goal image.

Observations follow LeRobot's env conventions, so `lerobot.envs.utils.preprocess_observation` maps them to
`observation.images.image`, `observation.images.goal` and `observation.state`:

    {"pixels": {"image": HxWx3 uint8, "goal": HxWx3 uint8}, "agent_pos": float32 proprioception}

Control follows MoDem: action repeat 2, fixed-length episodes (door 100, hammer 125, pen 50 agent steps), sparse
reward `success - 1` per agent step. The simulator's dense reward is reported in `info["dense_reward"]` for analysis
only (gymnasium-robotics 1.4.2 has a sign bug in its door/hammer palm terms); `info["oracle_reward"]` is the same with
that sign corrected (mj_envs' reward), which only the `oracle_dense_reward` diagnostic trains on.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from PIL import Image, UnidentifiedImageError

from lerobot_gcvrl.envs.camera import OffscreenCamera, load_model_with_cameras
from lerobot_gcvrl.envs.tasks import SUCCESS_THRESHOLDS, TASKS, TaskSpec
from lerobot_gcvrl.errors import GoalImageError  # a ValueError: the CLIs print its message alone
from lerobot_gcvrl.features import ENV_GOAL, ENV_IMAGE, ENV_PIXELS_KEY, ENV_STATE_KEY

CONTROL_DT = 0.01  # frame_skip 5 x timestep 0.002 s of every Adroit model
_ACTION_TOL = 1e-5  # float32 round-off of policies that clamp to [-1, 1]


def _with_cameras(sim_class: type, max_size: int) -> type:
    """Subclass of a gymnasium-robotics Adroit env whose model carries MoDem's view_1 camera."""

    def _initialize_simulation(self):
        model = load_model_with_cameras(self.fullpath, max_size)
        return model, mujoco.MjData(model)

    return type(f"{sim_class.__name__}WithCameras", (sim_class,), {"_initialize_simulation": _initialize_simulation})


def load_goal_image(goal: str | Path | np.ndarray, size: int) -> np.ndarray:
    """A user's goal image as a size x size x 3 uint8 array.

    `goal`: an image file (PNG/JPEG/...) or an HxWx3 (RGB) or HxWx4 (RGBA) uint8/uint16 array. 16-bit images are
    scaled to 8 bits (not clipped), an alpha channel is composited on black (what a transparent pixel shows), a
    non-square image is centre-cropped to a square (with a warning) before resizing.
    Images under 8 px a side, files PIL cannot read and files over PIL's decompression-bomb limit are refused.
    """
    min_side = 8  # px; smaller goal images are refused (the env's image_size is >= 8 too)
    what = "Goal image"
    if isinstance(goal, (str, Path)):
        path = Path(goal)
        what = f"Goal image {path}"
        if path.is_dir():
            raise GoalImageError(f"Goal image {path} is a directory, expected an image file (PNG, JPEG, ...).")
        if not path.is_file():
            raise FileNotFoundError(f"Goal image file not found: {path}")
        try:
            with Image.open(path) as img:
                img.load()
                if img.mode.startswith("I"):  # 16-bit (I;16*) or 32-bit integer grayscale: keep the full range
                    gray = np.asarray(img)
                    if img.mode == "I" and gray.size and gray.max() <= 255 and gray.min() >= 0:
                        gray = gray.astype(np.uint8)  # 8-bit values stored as 32-bit integers
                    elif gray.size and (gray.min() < 0 or gray.max() > 65535):
                        raise GoalImageError(f"{what}: integer pixels outside 0-65535 are not supported.")
                    else:
                        gray = gray.astype(np.uint16)
                    goal = np.repeat(gray[..., None], 3, axis=2)
                elif img.mode == "F":
                    raise GoalImageError(f"{what}: 32-bit float images are not supported; save it as an 8- or "
                                         "16-bit PNG.")
                elif img.mode in ("RGBA", "LA", "PA", "La", "RGBa") or "transparency" in img.info:
                    goal = np.asarray(img.convert("RGBA"))  # alpha composited on black below
                else:
                    goal = np.asarray(img.convert("RGB"))
        except Image.DecompressionBombError as exc:
            raise GoalImageError(f"{what} is too large to load safely ({exc}). Downscale it: the env uses "
                                 f"{size}x{size} px.") from exc
        except (UnidentifiedImageError, OSError) as exc:
            raise GoalImageError(f"{what} is not a readable image file: {exc}") from exc
    if not isinstance(goal, np.ndarray):
        raise TypeError(f"Goal image must be a path or a numpy array, got {type(goal).__name__}.")
    if goal.dtype.kind == "u" and goal.dtype.itemsize == 2:
        goal = np.round(goal.astype(np.float32) / 257.0).astype(np.uint8)  # 65535 -> 255
    elif goal.dtype != np.uint8:
        raise GoalImageError(f"{what} must be uint8 (0-255) or uint16 (0-65535), got dtype {goal.dtype}.")
    if goal.ndim != 3 or goal.shape[2] not in (3, 4):
        raise GoalImageError(f"{what} must be HxWx3 (RGB, channels last) or HxWx4 (RGBA), got shape "
                             f"{goal.shape}.")
    h, w = goal.shape[:2]
    if min(h, w) < min_side:
        raise GoalImageError(f"{what} is {w}x{h} px (width x height): too small to be a goal image (at least "
                             f"{min_side} px a side; the env shows {size}x{size}).")
    if goal.shape[2] == 4:  # composite on black: a transparent pixel shows black, not its stored colour
        alpha = goal[..., 3:].astype(np.float32) / 255.0
        goal = np.round(goal[..., :3].astype(np.float32) * alpha).astype(np.uint8)
    if h != w:
        side = min(h, w)
        top, left = (h - side) // 2, (w - side) // 2
        logging.getLogger(__name__).warning(
            "%s is %dx%d px, not square: using its centre %dx%d crop (the env's views are square).", what, w, h,
            side, side)
        goal = goal[top:top + side, left:left + side]
    if goal.shape[:2] != (size, size):
        goal = np.asarray(Image.fromarray(np.ascontiguousarray(goal)).resize((size, size), Image.Resampling.BILINEAR))
    return np.ascontiguousarray(goal)


class GoalImageAdroitEnv(gym.Env):
    """One Adroit task with a goal image; see the module docstring for the observation and reward contract."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        task: str = "door",
        image_size: int = 84,
        camera: str = "view_1",
        action_repeat: int = 2,
        episode_length: int | None = None,
        success_threshold: str = "modem",
        goal_image: str | Path | np.ndarray | None = None,
        hide_target: bool = False,
        render_mode: str | None = "rgb_array",
        render_size: int | None = None,
    ):
        if task not in TASKS:
            raise ValueError(f"Unknown task {task!r}; choose one of {sorted(TASKS)}.")
        if success_threshold not in SUCCESS_THRESHOLDS:
            raise ValueError(f"Unknown success_threshold {success_threshold!r}; choose one of {sorted(SUCCESS_THRESHOLDS)}.")
        for name, value in (("image_size", image_size), ("action_repeat", action_repeat)):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}.")
        if episode_length is not None and (not isinstance(episode_length, int) or episode_length < 1):
            raise ValueError(f"episode_length must be a positive int or None, got {episode_length!r}.")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}.")
        if hide_target and task != "pen":
            raise ValueError("hide_target only applies to the pen task (its visible target pen).")

        self.spec_task: TaskSpec = TASKS[task]
        self.task = task
        self.task_description = self.spec_task.description
        self.image_size, self.action_repeat = image_size, action_repeat
        self.episode_length = episode_length or self.spec_task.episode_length
        self.success_threshold = success_threshold
        self.render_mode = render_mode
        self.render_size = render_size or image_size
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / (CONTROL_DT * action_repeat)))}

        sim_class = _with_cameras(self.spec_task.sim_class, max(image_size, self.render_size))
        self.sim = sim_class(reward_type="dense")
        self.model, self.data = self.sim.model, self.sim.data
        if hide_target:
            target = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "target")
            self.model.geom_rgba[self.model.geom_bodyid == target, 3] = 0.0
        self.camera_name = camera
        self._camera = OffscreenCamera(self.model, task, camera, image_size, image_size)
        self._video_camera = (
            self._camera if self.render_size == image_size
            else OffscreenCamera(self.model, task, camera, self.render_size, self.render_size)
        )

        self._fixed_goal = None if goal_image is None else load_goal_image(goal_image, image_size)
        self._goal: np.ndarray | None = None
        self._t: int | None = None  # agent steps into the episode; None before the first reset
        self._sticky = False
        self._frame: np.ndarray | None = None
        self._episode_id, self._goal_video = 0, None  # goal image at video size, cached per episode

        action_dim = self.sim.action_space.shape[0]
        self.action_space = spaces.Box(-1.0, 1.0, (action_dim,), np.float32)
        img = spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
        self.observation_space = spaces.Dict(
            {
                ENV_PIXELS_KEY: spaces.Dict({ENV_IMAGE: img, ENV_GOAL: img}),
                ENV_STATE_KEY: spaces.Box(-np.inf, np.inf, (self.spec_task.state_dim,), np.float32),
            }
        )
        self._state_layout = self._make_state_layout()

    # ------------------------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        # The inner env draws this episode's randomisation (door position, board height, pen target) from its seed.
        self.sim.reset(seed=seed)
        self._t, self._sticky = 0, False
        self._episode_id += 1
        self._goal = self._fixed_goal if self._fixed_goal is not None else self.render_goal_state()
        obs = self._observation()
        return obs, {"is_success": False, "success_sticky": False, **self.task_progress()}

    def step(self, action):
        if self._t is None:
            raise RuntimeError("Call reset() before step().")
        if self._t >= self.episode_length:
            raise RuntimeError(f"The episode ended after {self.episode_length} steps; call reset().")
        dense, oracle = self._simulate(self._validate_action(action))
        self._t += 1
        progress = self.task_progress()
        success = self.spec_task.success(progress, SUCCESS_THRESHOLDS[self.success_threshold])
        self._sticky = self._sticky or success
        reward = float(success) - 1.0  # MoDem's sparse reward, per agent step
        truncated = self._t >= self.episode_length
        info = {"is_success": success, "success_sticky": self._sticky, "dense_reward": dense,
                "oracle_reward": oracle, **progress}
        return self._observation(), reward, False, truncated, info

    def _simulate(self, ctrl: np.ndarray) -> tuple[float, float]:
        """Apply one agent action (action_repeat sim steps); returns the sim's dense reward as gymnasium-robotics
        1.4.2 computes it, and the same with its door/hammer palm-term sign corrected (`oracle_reward`)."""
        dense = oracle = 0.0
        for _ in range(self.action_repeat):
            _, r, _, _, _ = self.sim.step(ctrl)
            dense += float(r)
            oracle += float(r) + self._palm_term_correction()
        # mj_step leaves positions one substep behind qpos; recompute them so that the frame, the proprioception and
        # the success test all show the stored state (re-rendering a saved state then gives the same pixels). The
        # dynamics are unchanged: the next mj_step recomputes everything from qpos, qvel and the warm start.
        mujoco.mj_forward(self.model, self.data)
        return dense, oracle

    def _palm_term_correction(self) -> float:
        """gymnasium-robotics 1.4.2 rewards +0.1 x (palm-to-handle / palm-to-hammer distance) where mj_envs (and
        MoDem) penalise it by -0.1 x the same distance; adding -0.2 x it gives mj_envs' term. Reads the positions
        the sim's own reward just used (before mj_forward). Pen's reward has no such term."""
        sim, data = self.sim, self.data
        if self.task == "door":
            return -0.2 * float(np.linalg.norm(data.site_xpos[sim.grasp_site_id] - data.site_xpos[sim.handle_site_id]))
        if self.task == "hammer":
            return -0.2 * float(np.linalg.norm(data.site_xpos[sim.S_grasp_site_id] - data.xpos[sim.obj_body_id]))
        return 0.0

    def oracle_reward_of(self, sim_state: np.ndarray, action) -> float:
        """The corrected dense reward (info["oracle_reward"]) of taking `action` from `sim_state`: how the
        oracle_dense_reward diagnostic labels demo transitions, which store states and actions but no dense
        reward. Leaves the sim in the resulting state; the episode's step count is untouched."""
        self.set_sim_state(sim_state)
        return self._simulate(self._validate_action(action))[1]

    def camera_frame(self) -> np.ndarray:
        """The policy camera's view of the current sim state (image_size), rendered now."""
        return self._camera.render(self.data)

    def render(self) -> np.ndarray:
        if self._video_camera is self._camera and self._frame is not None:
            return self._frame.copy()
        return self._video_camera.render(self.data)

    def close(self) -> None:
        self._camera.close()
        self._video_camera.close()
        self.sim.close()

    # ------------------------------------------------------------------------------------------- goal image
    @property
    def goal_image(self) -> np.ndarray:
        if self._goal is None:
            raise RuntimeError("No goal image before the first reset().")
        return self._goal

    def set_goal_image(self, goal: str | Path | np.ndarray | None) -> None:
        """Use this image (path or array) as the goal from now on; None goes back to rendered goal states."""
        self._fixed_goal = None if goal is None else load_goal_image(goal, self.image_size)
        self._goal_video = None
        if self._t is not None:
            self._goal = self._fixed_goal if self._fixed_goal is not None else self.render_goal_state()

    @contextmanager
    def _goal_state(self):
        """Temporarily put the sim in this episode's goal state; the episode's state is restored exactly after."""
        saved = self.get_sim_state()
        self.spec_task.goal_state(self.sim)
        mujoco.mj_forward(self.model, self.data)
        try:
            yield
        finally:
            self.set_sim_state(saved)

    def render_goal_state(self) -> np.ndarray:
        """Render this episode's goal state; the episode's own sim state is left exactly as it was."""
        with self._goal_state():
            return self._camera.render(self.data)

    def goal_video_frame(self) -> np.ndarray:
        """The goal image at render() size, for videos: this episode's goal state through the video camera (a
        user's goal image is resized); rendered once per episode."""
        if self._video_camera is self._camera:
            return self.goal_image
        if self._goal_video is None or self._goal_video[0] != self._episode_id:
            if self._fixed_goal is not None:
                frame = load_goal_image(self._fixed_goal, self.render_size)
            else:
                with self._goal_state():
                    frame = self._video_camera.render(self.data)
            self._goal_video = (self._episode_id, frame)
        return self._goal_video[1]

    def is_goal_state_successful(self) -> bool:
        """Whether the task's success test holds in the goal state (used by tests and to check goal renders)."""
        with self._goal_state():
            return self.spec_task.success(self.task_progress(), SUCCESS_THRESHOLDS[self.success_threshold])

    # ------------------------------------------------------------------------------------------- sim state
    def _make_state_layout(self) -> list[tuple[str, int]]:
        layout = [("physics", mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_INTEGRATION))]
        for attr, body in self.spec_task.randomised:
            layout.append((f"{body}.{attr}", getattr(self.model, attr).shape[1]))
        return layout

    @property
    def sim_state_layout(self) -> list[tuple[str, int]]:
        """(name, size) of each block of the flat sim-state vector: MuJoCo's mjSTATE_INTEGRATION state, then the
        model fields randomised at reset."""
        return list(self._state_layout)

    @property
    def sim_state_size(self) -> int:
        return sum(n for _, n in self._state_layout)

    def get_sim_state(self) -> np.ndarray:
        """Full simulator state as one float64 vector (layout: `sim_state_layout`)."""
        physics = np.empty(self._state_layout[0][1])
        mujoco.mj_getState(self.model, self.data, physics, mujoco.mjtState.mjSTATE_INTEGRATION)
        parts = [physics]
        for attr, body in self.spec_task.randomised:
            parts.append(getattr(self.model, attr)[self._body_id(body)].copy())
        return np.concatenate(parts)

    def set_sim_state(self, state: np.ndarray) -> None:
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (self.sim_state_size,):
            raise ValueError(f"Sim state must have shape ({self.sim_state_size},), got {state.shape}.")
        n = self._state_layout[0][1]
        for attr, body in self.spec_task.randomised:
            size = getattr(self.model, attr).shape[1]
            getattr(self.model, attr)[self._body_id(body)] = state[n : n + size]
            n += size
        mujoco.mj_setState(self.model, self.data, state[: self._state_layout[0][1]], mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(self.model, self.data)
        self._frame = None  # the cached camera frame no longer shows this state

    def _body_id(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    # ------------------------------------------------------------------------------------------- helpers
    def task_progress(self) -> dict[str, float]:
        """Privileged task measurements (door angle, nail distance, pen distance/orientation) for logs and experts."""
        return self.spec_task.progress(self.sim)

    def proprioception(self) -> np.ndarray:
        return self.spec_task.proprioception(self.sim).astype(np.float32)

    def _observation(self) -> dict:
        self._frame = self._camera.render(self.data)
        # Fresh arrays each step: callers keep observations (gymnasium contract).
        return {ENV_PIXELS_KEY: {ENV_IMAGE: self._frame, ENV_GOAL: self._goal.copy()},
                ENV_STATE_KEY: self.proprioception()}

    def _validate_action(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"Action must have shape {self.action_space.shape} for {self.task}, got {a.shape}.")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"Action contains NaN or inf: {a}")
        if np.any(np.abs(a) > 1.0 + _ACTION_TOL):
            raise ValueError(f"Actions must lie in [-1, 1]; got min {a.min():.4f}, max {a.max():.4f}.")
        return np.clip(a, -1.0, 1.0)

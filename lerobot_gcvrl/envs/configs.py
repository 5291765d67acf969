"""LeRobot env type `gcvrl_adroit`: `lerobot-eval --env.type=gcvrl_adroit --env.task=door` and the train loops."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

from lerobot_gcvrl.envs import dmc
from lerobot_gcvrl.errors import EnvConfigError, GCVRLInputError
from lerobot_gcvrl.features import (
    ACTION_KEY,
    ENV_GOAL_KEY,
    ENV_IMAGE_KEY,
    ENV_STATE_KEY,
    GOAL_KEY,
    IMAGE_KEY,
    STATE_KEY,
)
from lerobot_gcvrl.task_table import CAMERAS, SUCCESS_THRESHOLDS, TASK_TABLE
from lerobot_gcvrl.validation import check_made_policy_matches_env

SUCCESS_THRESHOLD_NAMES = tuple(SUCCESS_THRESHOLDS)  # modem, gymnasium
log = logging.getLogger(__name__)
LOG_INVALID = True  # False where the CLI prints the reason itself (lerobot-gcvrl-eval)


def _invalid(message: str, env_type: str = "gcvrl_adroit") -> EnvConfigError:
    # draccus wraps an error from __post_init__ into "Couldn't instantiate class GCVRLAdroitEnvConfig" (the CLIs
    # print the cause: lerobot_gcvrl/cli.py) and, for `env: EnvConfig | None` (lerobot-train, lerobot-gcvrl-train),
    # may drop it: log it too, so the user sees it either way.
    if LOG_INVALID:
        log.error("%s env: %s", env_type, message)
    return EnvConfigError(f"{env_type} env: {message}")


@EnvConfig.register_subclass("gcvrl_adroit")
@dataclass
class GCVRLAdroitEnvConfig(EnvConfig):
    task: str = "door"  # door | hammer | pen
    fps: int = 50  # control rate: 1 / (0.01 s x action_repeat 2)
    image_size: int = 84  # policy view, square; 224 for VIP-scale runs
    camera: str = "view_1"  # MoDem's oblique view; also fixed | vil_camera | free (probe's per-task free camera)
    action_repeat: int = 2  # as MoDem
    episode_length: int | None = None  # agent steps; None = MoDem's (door 100, hammer 125, pen 50)
    success_threshold: str = "modem"  # modem (door 1.0 rad, nail 0.02 m) | gymnasium (1.35 rad, 0.01 m)
    goal_image: str | None = None  # PNG to use as goal for every episode; None = render each episode's goal state
    hide_target: bool = False  # pen: hide the green target pen, so the goal is only in the goal image
    render_size: int | None = None  # size of render() frames (eval videos); None = image_size
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)
    # The policy config LeRobot's pipeline runs in this env, handed over by lerobot_hooks.py (not a config field).
    served_policy = None

    def __post_init__(self):
        if self.task not in TASK_TABLE:
            raise _invalid(f"Unknown gcvrl_adroit task {self.task!r}; choose one of {sorted(TASK_TABLE)}.")
        if self.camera not in CAMERAS:
            raise _invalid(f"Unknown camera {self.camera!r}; choose one of {list(CAMERAS)}.")
        if self.camera == "nail_view" and self.task != "hammer":
            raise _invalid(f"Camera 'nail_view' exists only in the hammer scene, not in {self.task!r}.")
        if self.success_threshold not in SUCCESS_THRESHOLD_NAMES:
            raise _invalid(
                f"Unknown success_threshold {self.success_threshold!r}; choose one of {list(SUCCESS_THRESHOLD_NAMES)}."
            )
        if self.image_size < 8:
            raise _invalid(f"image_size must be >= 8, got {self.image_size}.")
        if self.goal_image is not None and Path(self.goal_image).expanduser().is_dir():  # found here, not at gym.make
            raise _invalid(f"goal_image {self.goal_image} is a directory, expected an image file (PNG, JPEG, ...).")
        if self.goal_image is not None and not Path(self.goal_image).expanduser().is_file():
            raise _invalid(f"goal_image file not found: {self.goal_image}")
        info = TASK_TABLE[self.task]
        if self.episode_length is None:
            self.episode_length = info.episode_length
        size = (self.image_size, self.image_size, 3)
        self.features = {
            ACTION_KEY: PolicyFeature(type=FeatureType.ACTION, shape=(info.action_dim,)),
            ENV_STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(info.state_dim,)),
            ENV_IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=size),
            ENV_GOAL_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=size),
        }
        # Must equal what lerobot.envs.utils.preprocess_observation makes of our {"pixels": {...}} dict.
        self.features_map = {
            ACTION_KEY: ACTION_KEY,
            ENV_STATE_KEY: STATE_KEY,
            ENV_IMAGE_KEY: IMAGE_KEY,
            ENV_GOAL_KEY: GOAL_KEY,
        }

    def get_env_processors(self):
        # LeRobot calls this as make_env_pre_post_processors(env_cfg=self, policy_cfg=...) after making the policy and
        # before lerobot-eval's first rollout / lerobot-train's first step: check the policy's shapes against this
        # env there, instead of a raw matmul/conv shape error mid-rollout.
        if self.served_policy is not None:
            check_made_policy_matches_env(self.served_policy, self)
        return super().get_env_processors()

    @property
    def package_name(self) -> str:
        return "lerobot_gcvrl"  # imported by create_envs (and vector-env workers) when the gym id is missing

    @property
    def gym_id(self) -> str:
        return TASK_TABLE[self.task].gym_id

    @property
    def gym_kwargs(self) -> dict:
        return {
            "image_size": self.image_size,
            "camera": self.camera,
            "action_repeat": self.action_repeat,
            "episode_length": self.episode_length,
            "success_threshold": self.success_threshold,
            "goal_image": self.goal_image,
            "hide_target": self.hide_target,
            "render_mode": "rgb_array",
            "render_size": self.render_size,
            "max_episode_steps": self.episode_length,
        }


@EnvConfig.register_subclass("dmc")
@dataclass
class DMCEnvConfig(EnvConfig):
    """LeRobot env type `dmc`: a DeepMind Control Suite task from state (envs/dmc.py), the learner's fidelity
    benchmark against TD-MPC's published curves: `--env.type=dmc --env.task=cartpole-swingup`."""

    task: str = "cartpole-swingup"  # any suite domain-task (TD-MPC's names: cup-catch = ball_in_cup-catch)
    fps: int = 12  # informative only; the env's render_fps is 1 / (control timestep x action repeat)
    action_repeat: int | None = None  # None = TD-MPC's: cartpole 8, walker and finger 2, others 4
    episode_length: int | None = None  # agent steps; None = 1000 // action_repeat (the suite's 1000 control steps)
    render_size: int | None = None  # eval video frames; None = 224
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        try:
            dmc.split_task(self.task)
        except ValueError as exc:
            raise _invalid(str(exc), "dmc") from exc
        if self.action_repeat is None:
            self.action_repeat = dmc.default_action_repeat(self.task)
        if self.action_repeat < 1:
            raise _invalid(f"action_repeat must be >= 1, got {self.action_repeat}.", "dmc")
        if self.episode_length is None:
            self.episode_length = dmc.CONTROL_STEPS // self.action_repeat
        self.features = {
            ACTION_KEY: PolicyFeature(type=FeatureType.ACTION, shape=(self.action_dim,)),
            ENV_STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(self.state_dim,)),
        }
        self.features_map = {ACTION_KEY: ACTION_KEY, ENV_STATE_KEY: STATE_KEY}

    def _spec(self) -> tuple[int, int]:
        """(state_dim, action_dim) from the suite (loads the task once; its name is checked there)."""
        if not hasattr(self, "_dims"):
            try:
                env = dmc.DMCStateEnv(self.task, action_repeat=self.action_repeat)
            except ValueError as exc:
                raise _invalid(str(exc), "dmc") from exc
            self._dims = (env.state_dim, env.action_space.shape[0])
            env.close()
        return self._dims

    @property
    def state_dim(self) -> int:
        return self._spec()[0]

    @property
    def action_dim(self) -> int:
        return self._spec()[1]

    @property
    def package_name(self) -> str:
        return "lerobot_gcvrl"

    @property
    def gym_id(self) -> str:
        return dmc.GYM_ID

    @property
    def gym_kwargs(self) -> dict:
        return {"task": self.task, "action_repeat": self.action_repeat, "episode_length": self.episode_length,
                "render_mode": "rgb_array", "render_size": self.render_size, "max_episode_steps": self.episode_length}

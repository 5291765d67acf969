"""DeepMind Control Suite tasks from state, as TD-MPC runs them (its src/env.py): the learner's fidelity benchmark.

One gymnasium env per `domain-task` (e.g. "cartpole-swingup"): the suite's observation dict flattened into one float32
`agent_pos` vector (LeRobot's observation.state), actions in [-1, 1] rescaled to the task's action bounds, the same
action repeated `action_repeat` times with the rewards summed, 1000 control steps per episode (1000 // action_repeat
agent steps), never terminated early. No camera and no goal image: render() is only for eval videos. No success
either: `info["is_success"]` is always False and the env's reward (its `sparse_rewards` in the loop's episodes) is the
suite's own dense reward.

dm-control is an optional dependency (`pip install -e '.[dmc]'`), imported when an env is made.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from lerobot_gcvrl.features import ENV_STATE_KEY

GYM_ID = "lerobot_gcvrl/DMCState-v0"  # registered in envs/__init__.py; the task is a make() argument
# TD-MPC's action repeat per domain (its cfgs/tasks/*.yaml); every other domain uses DEFAULT_ACTION_REPEAT.
ACTION_REPEAT = {"cartpole": 8, "walker": 2, "finger": 2}
DEFAULT_ACTION_REPEAT = 4
CONTROL_STEPS = 1000  # the suite's episode length in control steps
# TD-MPC's short names for suite domains.
DOMAIN_ALIASES = {"cup": "ball_in_cup"}
INSTALL_HINT = "dm-control is not installed: pip install -e '.[dmc]' (make setup installs it)."


def split_task(name: str) -> tuple[str, str]:
    """"cartpole-swingup" -> ("cartpole", "swingup"); "cup-catch" -> ("ball_in_cup", "catch")."""
    domain, sep, task = name.replace("-", "_").partition("_")
    if not sep or not task:
        raise ValueError(f"DMC task {name!r} must be 'domain-task', e.g. 'cartpole-swingup'.")
    return DOMAIN_ALIASES.get(domain, domain), task


def default_action_repeat(name: str) -> int:
    return ACTION_REPEAT.get(split_task(name)[0], DEFAULT_ACTION_REPEAT)


def check_task(name: str) -> tuple[str, str]:
    """The (domain, task) of a suite task name, or one ValueError that lists the suite's tasks."""
    domain, task = split_task(name)
    try:
        from dm_control import suite  # lazy: the optional [dmc] extra
    except ImportError as exc:
        raise ImportError(INSTALL_HINT) from exc
    if (domain, task) not in suite.ALL_TASKS:
        known = ", ".join(f"{d}-{t}" for d, t in sorted(suite.ALL_TASKS))
        raise ValueError(f"Unknown DMC task {name!r}; choose one of: {known}.")
    return domain, task


class DMCStateEnv(gym.Env):
    """A DMControl task from state (see the module docstring). reset(seed=s) reseeds the task's random initial state,
    so one seed gives one episode start, as the Adroit envs."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, task: str = "cartpole-swingup", action_repeat: int | None = None,
                 episode_length: int | None = None, render_mode: str | None = "rgb_array",
                 render_size: int | None = None, max_episode_steps: int | None = None):
        domain, name = check_task(task)
        from dm_control import suite  # lazy: the optional [dmc] extra (check_task said how to install it)

        self.task, self.domain = task, domain
        self.task_description = f"DeepMind Control Suite {domain} {name} from state"  # lerobot-eval reads both
        self.action_repeat = action_repeat or default_action_repeat(task)
        if self.action_repeat < 1:
            raise ValueError(f"action_repeat must be >= 1, got {self.action_repeat}.")
        self.episode_length = episode_length or CONTROL_STEPS // self.action_repeat
        self._env = suite.load(domain, name, task_kwargs={"random": 0}, visualize_reward=False)
        spec = self._env.action_spec()
        self._low, self._high = spec.minimum.astype(np.float64), spec.maximum.astype(np.float64)
        state_dim = sum(int(np.prod(v.shape)) for v in self._env.observation_spec().values())
        self.observation_space = gym.spaces.Dict(
            {ENV_STATE_KEY: gym.spaces.Box(-np.inf, np.inf, (state_dim,), np.float32)})
        self.action_space = gym.spaces.Box(-1.0, 1.0, spec.shape, np.float32)
        self.render_mode, self.render_size = render_mode, render_size or 224
        fps = round(1.0 / (self._env.control_timestep() * self.action_repeat))
        self.metadata = {**self.metadata, "render_fps": fps}
        self._t = 0

    @property
    def state_dim(self) -> int:
        return self.observation_space[ENV_STATE_KEY].shape[0]

    def _obs(self, time_step) -> dict:
        flat = np.concatenate([np.asarray(v, np.float64).ravel() for v in time_step.observation.values()])
        return {ENV_STATE_KEY: flat.astype(np.float32)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:  # the suite draws the initial state from the task's RandomState
            self._env.task.random.seed(seed)
        self._t = 0
        return self._obs(self._env.reset()), {"is_success": False}

    def step(self, action):
        action = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        scaled = self._low + (action + 1.0) * 0.5 * (self._high - self._low)
        reward = 0.0
        for _ in range(self.action_repeat):
            time_step = self._env.step(scaled)
            reward += time_step.reward or 0.0
            if time_step.last():
                break
        self._t += 1
        truncated = bool(time_step.last() or self._t >= self.episode_length)
        info = {"is_success": False, "dense_reward": reward}
        return self._obs(time_step), float(reward), False, truncated, info

    def render(self):
        camera = 2 if self.domain == "quadruped" else 0  # as TD-MPC
        return self._env.physics.render(self.render_size, self.render_size, camera_id=camera)

    def close(self):
        if hasattr(self._env, "close"):
            self._env.close()

"""True-simulator MPPI expert for the goal-image Adroit envs (it makes the demos; the learner never plans here).

Each agent step: save the env's full MuJoCo state, sample K action sequences around the current mean (Gaussian
noise at a few knots, linearly interpolated over the H agent steps; the unperturbed mean is one of the K), roll
each out on a planning copy of the model made after reset (the per-episode randomisation lives in the model),
score it with the task's dense reward terms (`costs.py`), take the softmax-weighted mean, execute its first action
through the env (same action repeat), shift the mean by one step.

Settings measured on a 2-core CPU: horizon 20 env steps, 64 samples, noise 0.3,
temperature 10, 4 knots solved door and hammer. Here the horizon counts agent steps (action repeat 2), so
horizon 10 looks as far ahead (0.2 s) as those 20 env steps and costs the same per plan. Pen has its own settings
(PEN_SETTINGS: 128 samples, noise 0.5, horizon 15 and its own cost weights), measured over target angles by
benchmarks/bench_pen_expert.py.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from lerobot_gcvrl.experts.costs import PLANNING_REWARDS


# The pen expert's settings (issue 16). Tuned on hard targets of seeds 0-19 (3, 6, 17: 108-129 degrees), measured on
# seeds 100-119. The cost keys are experts.costs.PEN_COST_DEFAULTS'.
PEN_SETTINGS = {"horizon": 15, "noise_std": 0.5, "num_samples": 128,
                "cost": {"vel": 0.0, "lin_vel": 0.2, "angle": 6.0, "dist_xy": 10.0}}
# The probe's pen settings (what recorded the first pen demos, seeds 1, 5, 7, 8, 12).
PEN_PROBE_SETTINGS = {"horizon": 15, "noise_std": 0.15}


@dataclass
class MPPIConfig:
    horizon: int = 10  # agent steps looked ahead (x action repeat 2 = 0.2 s of simulated time)
    num_samples: int = 64  # candidate sequences per step, the mean included
    num_iterations: int = 1  # refinements per step (the probe solved door/hammer with 1)
    noise_std: float = 0.3  # Gaussian noise at the knots, in the [-1, 1] action scale
    temperature: float = 10.0  # weights exp(T (R - Rmax) / (Rmax - Rmin)): scale-free in the reward
    num_knots: int = 4  # noise knots over the horizon, linearly interpolated (smooth candidates)
    noslip_iterations: int = 0  # planning copy only (env keeps 20): ~1.4x faster rollouts, plans still transfer
    discount: float = 1.0  # weight gamma^t of the t-th planning reward
    cost: dict = field(default_factory=dict)  # planning-reward weights (pen: costs.PEN_COST_DEFAULTS keys)

    @classmethod
    def for_task(cls, task: str, **overrides) -> "MPPIConfig":
        """Per-task settings. door, hammer: the probe's. pen (issue 16): horizon 15, 128 samples, noise 0.5 and a
        cost that pulls by the angle to the target, damps only the pen's linear velocity and keeps its centre over
        the start horizontally (benchmarks/bench_pen_expert.py, results/demos/pen_expert.json: seeds 100-119,
        targets beyond 90 degrees; the probe's pen settings were horizon 15, noise 0.15, 64 samples, default cost)."""
        base = {"door": {}, "hammer": {}, "pen": PEN_SETTINGS}[task]
        return cls(**{**copy.deepcopy(base), **overrides})

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class MPPIExpert:
    """MPPI on the true simulator. Call `reset(env)` after every `env.reset()`, then `act(env)` each step."""

    task: str
    config: MPPIConfig = field(default_factory=MPPIConfig)
    seed: int | None = None

    def __post_init__(self):
        if self.task not in PLANNING_REWARDS:
            raise ValueError(f"No planning reward for task {self.task!r}; choose one of {sorted(PLANNING_REWARDS)}.")
        c = self.config
        if c.horizon < 1 or c.num_samples < 1 or c.num_iterations < 1 or c.num_knots < 2:
            raise ValueError(f"Invalid MPPI settings: {c}")
        if c.cost and self.task != "pen":
            raise ValueError(f"Cost weights are only defined for the pen task, got {c.cost} for {self.task!r}.")
        self._rng = np.random.default_rng(self.seed)
        self._model: mujoco.MjModel | None = None

    def reset(self, env, seed: int | None = None) -> None:
        """Make the planning copy of this episode's model and a zero mean sequence."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._model = copy.deepcopy(env.model)
        self._model.opt.noslip_iterations = self.config.noslip_iterations
        self._data = mujoco.MjData(self._model)
        self._reward = PLANNING_REWARDS[self.task](self._model, **self.config.cost)
        self._act_mean = np.asarray(env.sim.act_mean, dtype=np.float64)
        self._act_rng = np.asarray(env.sim.act_rng, dtype=np.float64)
        self._nstep = env.sim.frame_skip * env.action_repeat  # physics steps per agent step
        self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state = np.empty(mujoco.mj_stateSize(self._model, self._state_spec))
        self._mean = np.zeros((self.config.horizon, env.action_space.shape[0]))
        # Linear interpolation from knots to steps: (H, num_knots) matrix.
        h, k = self.config.horizon, self.config.num_knots
        t = np.linspace(0.0, k - 1.0, h) if h > 1 else np.zeros(1)
        self._interp = np.maximum(0.0, 1.0 - np.abs(t[:, None] - np.arange(k)[None, :]))

    def act(self, env) -> np.ndarray:
        """The next action in [-1, 1] (float32) for `env`'s current state; env's state is left untouched."""
        if self._model is None:
            raise RuntimeError("Call expert.reset(env) after env.reset() first.")
        mujoco.mj_getState(env.model, env.data, self._state, self._state_spec)
        if hasattr(self._reward, "plan_start"):
            self._reward.plan_start(env.data)  # e.g. the pen's sub-goal axis for this plan
        c = self.config
        for _ in range(c.num_iterations):
            knots = self._rng.normal(0.0, c.noise_std, (c.num_samples, c.num_knots, self._mean.shape[1]))
            knots[0] = 0.0  # the current mean is always a candidate
            candidates = np.clip(self._mean[None] + np.einsum("hk,nka->nha", self._interp, knots), -1.0, 1.0)
            returns = np.array([self._rollout(seq) for seq in candidates])
            spread = max(returns.max() - returns.min(), 1e-8)
            weights = np.exp(c.temperature * (returns - returns.max()) / spread)
            self._mean = np.einsum("n,nha->ha", weights / weights.sum(), candidates)
        action = self._mean[0].copy()
        self._mean = np.concatenate([self._mean[1:], self._mean[-1:]])
        self.last_return = float(returns.max())
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def _rollout(self, actions: np.ndarray) -> float:
        model, data = self._model, self._data
        mujoco.mj_setState(model, data, self._state, self._state_spec)
        total, gamma = 0.0, 1.0
        for a in actions:
            data.ctrl[:] = self._act_mean + a * self._act_rng
            mujoco.mj_step(model, data, nstep=self._nstep)
            total += gamma * self._reward(data)
            gamma *= self.config.discount
        return total

"""Config of the `gcvrl_tdmpc` policy: TD-MPC (Eq. 1-2 of the seed) as MoDem uses it on Adroit.

Every default is MoDem's Adroit setting (facebookresearch/modem cfgs/config.yaml + cfgs/suite/adroit.yaml) unless the
comment says otherwise. "Step" in the schedules means agent steps (after action repeat), as in MoDem.

Phase switching: `phase="bc"` (MoDem phase 1, loss = MSE(pi(h(aug(o_0))), a_0)) or `phase="tdmpc"` (Eq. 2 + the policy
loss, plus `bc_coef` x the BC loss). `GCVRLTDMPCPolicy.set_phase()` flips it at run time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig

from lerobot_gcvrl.features import GOAL_KEY
from lerobot_gcvrl.policies.gcvrl_tdmpc.optim import FusedAdamConfig
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec

PHASES = ("bc", "tdmpc")
EVAL_ACTIONS = ("mean", "elite")


@PreTrainedConfig.register_subclass("gcvrl_tdmpc")
@dataclass
class GCVRLTDMPCConfig(PreTrainedConfig):
    # --- Inputs ----------------------------------------------------------------------------------------------
    # Frames stacked channel-wise into the image encoder (MoDem: 2). The observation window therefore starts at
    # -(frame_stack - 1) (windows.py); lerobot pads (repeats frame 0) at an episode start, MoDem's reset behaviour.
    frame_stack: int = 2
    # Feed the episode's goal image to the encoder as extra channels (off = MoDem; needed when the goal changes per
    # episode, e.g. pen). When off, the goal key is ignored even if it is among the input features.
    use_goal_image: bool = False
    # Key of the goal image. It is never treated as a camera; every other VISUAL input feature is a camera.
    goal_image_key: str = GOAL_KEY
    # Images arrive in [0, 1] (MoDem's x/255), state raw (MoDem feeds raw proprioception), actions already in
    # [-1, 1]: all identity. Set STATE to MEAN_STD if a state feature is badly scaled.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    # --- Training phase --------------------------------------------------------------------------------------
    # "bc": phase-1 policy pretraining; "tdmpc": the world-model + value + policy loss (phases 2-3).
    phase: str = "tdmpc"
    # Weight of the BC term MSE(pi(z_0), a_0) in the "tdmpc" phase (0 = MoDem; >0 = BC-regularised TD-MPC, e.g. when
    # lerobot-train fits the world model on demos only).
    bc_coef: float = 0.0

    # --- Architecture (Eq. 1: h, d, R, Q1/Q2, pi) -----------------------------------------------------------
    latent_dim: int = 50  # z size
    mlp_dim: int = 512  # hidden width of d, R, Q, pi
    enc_dim: int = 256  # hidden width of the state encoder and of the image/state fuse MLP
    num_channels: int = 32  # conv channels of the image encoder
    # Conv stack 7s2, 5s2, then 3x3 stride-2 convs while the map stays >= 2 px (84 px: 2 of them, as TD-MPC's pixel
    # encoder; 224 px: 4, as MoDem's). 0 = that automatic rule, else exactly this many 3x3 stride-2 convs.
    num_3x3_convs: int = 0

    # --- Loss (Eq. 2) ----------------------------------------------------------------------------------------
    horizon: int = 5  # H: latent rollout length in training and maximal planning horizon
    discount: float = 0.99  # gamma
    rho: float = 0.5  # temporal weight rho^t of each horizon step
    consistency_coef: float = 2.0  # latent consistency ||d(z_t, a_t) - h_target(o_{t+1})||^2
    reward_coef: float = 0.5  # reward regression ||R(z_t, a_t) - r_t||^2
    value_coef: float = 0.1  # TD loss of both Qs vs r_t + gamma * min Q_target(z_{t+1}, pi(z_{t+1}))
    pi_coef: float = 1.0  # weight of the policy loss -sum_t rho^t min Q(sg(z_t), pi(sg(z_t))) (MoDem: own optimizer)
    loss_clamp: float = 1e4  # per-sample clamp of each model loss term, as TD-MPC
    random_shift_ratio: float = 1 / 21  # DrQ shift pad = int(image_size * ratio): 4 px at 84, 10 px at 224
    tau: float = 0.01  # EMA rate of the target encoder and target Qs
    update_freq: int = 2  # EMA every this many update() calls
    # The sampler never starts a window in the last n frames of an episode (MoDem gives them priority 0 in its PER).
    drop_n_last_frames: int = 5

    # --- Optimiser (one Adam over the online model; the policy loss cannot move Q or the encoder) ------------
    optimizer_lr: float = 3e-4
    optimizer_grad_clip_norm: float = 10.0
    # torch's fused Adam (the same update in one pass, ~4x faster on CPU); false = the per-parameter loop, whose numbers
    # runs before commit 53c40d7 have bit for bit (benchmarks/same_learning.py compares whole runs with a checkout)
    optimizer_fused: bool = True

    # --- Planning (MPPI in latent space) ---------------------------------------------------------------------
    use_mpc: bool = True  # False: act with the policy prior pi(z) only (MoDem's seeding phase)
    iterations: int = 8  # MPPI iterations (Adroit 8)
    num_samples: int = 512  # Gaussian action sequences per iteration
    num_elites: int = 64  # top-k sequences refitted
    num_pi_trajs: int = 25  # policy-prior sequences (mixture_coef 0.05 x 512, rounded up as MoDem)
    temperature: float = 0.5  # elite weights exp(temperature * (v - max v))
    momentum: float = 0.1  # mean <- momentum * mean + (1 - momentum) * elite mean
    max_std: float = 2.0  # initial sampling std (and its upper clamp)
    # Noise std of pi in planning rollouts, TD targets and the policy loss: the one exploration-noise setting (MoDem's
    # min_std); prior_std and online.seed_noise_std default to it.
    min_std: float = 0.05
    prior_noise_clip: float = 0.3  # pi's Gaussian noise is clipped to +-this (TruncatedNormal as TD-MPC)
    # Linear schedules (init, final, duration in agent steps) on policy.set_training_step(step):
    horizon_schedule: tuple[float, float, float] = (1.0, 5.0, 25000.0)  # planning horizon 1 -> 5
    std_schedule: tuple[float, float, float] = (0.1, 0.05, 12500.0)  # lower clamp of the MPPI std 0.1 -> 0.05
    # Noise std of select_action(..., use_prior=True) in train mode (MoDem seeding: pi(z) + clipped N(0, min_std)).
    # None = min_std; a number overrides it (older checkpoints store 0.05, the same value).
    prior_std: float | None = None

    # --- TD-MPC / MoDem update and acting details (results/fidelity measures them; off = this project's choice,
    # kept as the default so that every earlier run resumes and replays unchanged) ----------------------------
    # Policy update as TD-MPC and MoDem: after the model's optimizer step, against the updated Q, with its own
    # gradient clip (optimizer_grad_clip_norm over pi's parameters). Off: one loss (model + policy) and one clip
    # over both, the policy loss against Q before the step. (One Adam serves both: pi's parameters get no model
    # gradient, so Adam's per-parameter state is the same as with TD-MPC's second Adam.)
    separate_pi_update: bool = False
    # pi's clipped noise then the clamp to [-1, 1] with a straight-through gradient (TD-MPC's TruncatedNormal);
    # off: the plain clamp, whose gradient is 0 where the noisy action leaves [-1, 1]. Same values either way.
    pi_straight_through: bool = False
    # Eval-mode action: "mean" (MPPI's mean, this project's) or "elite" (one elite drawn by its score, no noise:
    # TD-MPC's and MoDem's eval_mode).
    eval_action: str = "mean"
    # Values of the policy-prior trajectories re-estimated every MPPI iteration (TD-MPC: they are part of each
    # iteration's sample; their terminal Q sees fresh pi noise); off: estimated once per plan.
    pi_value_every_iteration: bool = False

    # --- CPU speed (not MoDem settings; results are unchanged up to precision) ------------------------------
    # Run convs/matmuls in bfloat16 (fast on AMX CPUs / GPUs); losses stay fp32. Where the device has no native
    # bf16 (e.g. AVX2-only CPUs) the policy runs fp32 and says so once (precision.py).
    bf16_autocast: bool = False
    # Under bf16_autocast, R's and Q's last layers in fp32: bf16 outputs round Q ~100 to 0.5-1 and cost the shipped
    # cartpole policy 0.8 % of its return (6.7 of 864, every episode); fp32 heads recover it (results/fidelity,
    # "Precision"). No effect in fp32.
    fp32_value_out: bool = True
    # NHWC frame stacks and convs: oneDNN's fast conv layout on CPU (bf16 update ~2x faster than NCHW, fp32 ~1.2x,
    # benchmarks/bench_tdmpc.py); the stacks are built NHWC directly, so there is no conversion cost.
    channels_last: bool = True

    def __post_init__(self):
        super().__post_init__()
        if self.phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {self.phase!r}.")
        if self.frame_stack < 1 or self.horizon < 1:
            raise ValueError("frame_stack and horizon must be >= 1.")
        if self.num_elites > self.num_samples + self.num_pi_trajs:
            raise ValueError("num_elites must be <= num_samples + num_pi_trajs.")
        if self.eval_action not in EVAL_ACTIONS:
            raise ValueError(f"eval_action must be one of {EVAL_ACTIONS}, got {self.eval_action!r}.")
        if self.n_obs_steps != 1:
            raise ValueError("Use frame_stack for observation history; n_obs_steps must stay 1.")

    # --- LeRobot hooks ---------------------------------------------------------------------------------------
    # (lerobot-train's input checks run after TrainPipelineConfig.validate(), which calls this: lerobot_hooks.py)
    def get_optimizer_preset(self) -> FusedAdamConfig:
        return FusedAdamConfig(lr=self.optimizer_lr, grad_clip_norm=self.optimizer_grad_clip_norm,
                               fused=self.optimizer_fused)

    def get_scheduler_preset(self) -> None:
        return None

    @property
    def camera_keys(self) -> list[str]:
        return [k for k in self.image_features if k != self.goal_image_key]

    @property
    def state_only(self) -> bool:
        """No camera: TD-MPC's state modality (e.g. DMControl), the encoder is an MLP on observation.state."""
        return not self.camera_keys

    def validate_features(self) -> None:
        if self.action_feature is None:
            raise ValueError("gcvrl_tdmpc needs an `action` output feature.")
        if self.state_only:
            if self.robot_state_feature is None:
                raise ValueError(f"gcvrl_tdmpc needs a camera (besides {self.goal_image_key!r}) or observation.state.")
            if self.frame_stack != 1 or self.use_goal_image:
                raise ValueError("A state-only gcvrl_tdmpc (no camera) takes frame_stack=1 and use_goal_image=false, "
                                 f"got frame_stack={self.frame_stack}, use_goal_image={self.use_goal_image}.")
            return
        shapes = {tuple(self.image_features[k].shape) for k in self.camera_keys}
        if self.use_goal_image:
            if self.goal_image_key not in self.image_features:
                raise ValueError(f"use_goal_image=True but {self.goal_image_key!r} is not an input feature.")
            shapes.add(tuple(self.image_features[self.goal_image_key].shape))
        if len(shapes) != 1:
            raise ValueError(f"All encoder images must share one shape, got {shapes}.")
        for key, ft in self.input_features.items():
            if ft.type is FeatureType.ENV:
                raise ValueError(f"observation.environment_state ({key}) is not supported; use observation.state.")

    # The training window of the current phase (windows.py). Whoever samples "tdmpc" windows must read them with
    # phase="tdmpc".
    @property
    def window(self) -> WindowSpec:
        return WindowSpec.for_phase(self.frame_stack, self.horizon, self.phase)

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(self.window.observation)

    @property
    def action_delta_indices(self) -> list[int] | None:
        return _as_list(self.window.action)

    @property
    def reward_delta_indices(self) -> list[int] | None:
        return _as_list(self.window.reward)


def _as_list(offsets: tuple[int, ...] | None) -> list[int] | None:
    return None if offsets is None else list(offsets)

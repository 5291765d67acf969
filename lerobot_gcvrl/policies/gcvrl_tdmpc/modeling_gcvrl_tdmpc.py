"""`gcvrl_tdmpc`: the LeRobot-facing glue around the world model (world_model.py), MPPI (planner.py) and losses (losses.py).

Batch contract of `forward` (lerobot-train's delta_timestamps format, the config's `window`, windows.py):
  every camera key and observation.state: (B, frame_stack + H, ...) = frames -(frame_stack-1) .. H
  action (B, H, A); next.reward (B, H); `<key>_is_pad` (B, T) masks.
  Images float in [0, 1] (LeRobot's loader) or uint8 as stored (the replay buffer; the goal image may then be one
  (B, 3, h, w) per sample). In the "bc" phase shorter windows also work (only o_0 and a_0 are used).

Acting: `select_action(obs)` on single-step observations (B, 3, h, w) / (B, S): MPPI (train mode: explore; eval mode:
the mean), or the policy prior with `use_prior=True` (or config.use_mpc=False): pi(z) + clipped N(0, std) noise, std =
`std` argument, else config.prior_std (None = config.min_std) in train mode and 0 in eval mode.
"""

from __future__ import annotations

from collections import deque

import torch
from safetensors import SafetensorError
from torch import Tensor

from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE, REWARD

from lerobot_gcvrl.errors import DamagedCheckpointError, FeatureMismatchError, NonFiniteLossError
from lerobot_gcvrl.features import PER_WEIGHT_KEY
from lerobot_gcvrl.policies.gcvrl_tdmpc import losses
from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import PHASES, GCVRLTDMPCConfig
from lerobot_gcvrl.policies.gcvrl_tdmpc.planner import plan
from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import resolve_bf16
from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import (
    TargetModel,
    WorldModel,
    linear_schedule,
    shift_pad,
    shifted_stacks,
)


class GCVRLTDMPCPolicy(PreTrainedPolicy):
    config_class = GCVRLTDMPCConfig
    name = "gcvrl_tdmpc"

    def __init__(self, config: GCVRLTDMPCConfig, dataset_stats=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.camera_keys = config.camera_keys
        in_channels, self.image_size = 0, 0  # state-only (no camera): TD-MPC's state encoder
        if self.camera_keys:
            self.image_size = config.image_features[self.camera_keys[0]].shape[-1]  # (3, h, w)
            in_channels = sum(config.image_features[k].shape[0] for k in self.camera_keys) * config.frame_stack
            if config.use_goal_image:
                in_channels += config.image_features[config.goal_image_key].shape[0]
        state_ft = config.robot_state_feature
        self.state_key = OBS_STATE if state_ft is not None else None
        state_dim = state_ft.shape[0] if state_ft is not None else 0
        action_dim = config.action_feature.shape[0]
        self.model = WorldModel(in_channels, self.image_size, state_dim, action_dim, config)
        self.model_target = TargetModel(self.model)
        # Persisted counters: the agent step driving the schedules, and the number of update() calls (EMA cadence).
        self.register_buffer("training_step", torch.zeros((), dtype=torch.long))
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))
        self._stack_workspace: dict[str, Tensor] = {}  # padded-frame buffers reused across training batches
        self.td_priority: Tensor | None = None  # (B,) new replay priorities of the last tdmpc-phase forward's windows
        self._pi_inputs: tuple[Tensor, Tensor] | None = None  # (zs, z_mask) of the last forward(defer_pi=True)
        self.reset()

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """LeRobot's loader, with errors that name the file: a damaged file ("header too large", "incomplete
        metadata") or weights of another shape (a policy trained on another task or image size)."""
        try:
            loaded = super()._load_as_safetensor(model, model_file, map_location, strict)
        except SafetensorError as exc:
            raise DamagedCheckpointError(model_file, f"not a readable safetensors file ({exc}); the checkpoint is "
                                         "damaged (truncated or overwritten).") from exc
        except RuntimeError as exc:
            if "size mismatch" not in str(exc):
                raise
            feats = {**model.config.input_features, **model.config.output_features}
            first = next((line.strip() for line in str(exc).splitlines() if "size mismatch" in line), str(exc))
            raise FeatureMismatchError(
                f"{model_file}: the weights do not fit a policy with the features "
                f"{', '.join(f'{k} {tuple(v.shape)}' for k, v in feats.items())} (the env's, if it was made from "
                f"--env.*): {first} Pass the env options it was trained with (--env.task, --env.image_size).") from exc
        # lerobot-eval and lerobot-gcvrl-eval would evaluate a diverged checkpoint silently (0 %)
        bad = [k for k, t in loaded.state_dict().items() if t.is_floating_point() and not torch.isfinite(t).all()]
        if bad:
            raise DamagedCheckpointError(model_file, f"holds non-finite weights ({len(bad)} tensors, e.g. "
                                         f"{', '.join(bad[:3])}): it was written after training diverged. Evaluate "
                                         "an earlier checkpoint.")
        return loaded

    # ---------------------------------------------------------------- LeRobot API
    def get_optim_params(self):
        return self.model.parameters()  # one optimizer; the target is updated by EMA only

    def reset(self):
        """Clear the frame-stack queue and the MPPI warm-start mean (call at every episode start)."""
        self._frames: deque[Tensor] = deque(maxlen=self.config.frame_stack)
        self._prev_mean: Tensor | None = None

    def set_phase(self, phase: str) -> None:
        """"bc" (MoDem phase 1) or "tdmpc" (Eq. 2 + policy loss); same as setting config.phase."""
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {phase!r}.")
        self.config.phase = phase

    def set_training_step(self, step: int) -> None:
        """Agent step driving the horizon and std schedules (persisted in checkpoints)."""
        self.training_step.fill_(int(step))

    @property
    def plan_horizon(self) -> int:
        step = int(self.training_step)
        return max(1, int(min(self.config.horizon, linear_schedule(self.config.horizon_schedule, step))))

    @property
    def plan_std_floor(self) -> float:
        """Lower clamp of MPPI's sampling std (std_schedule; not config.min_std, pi's noise)."""
        return linear_schedule(self.config.std_schedule, int(self.training_step))

    def update(self) -> None:
        """EMA of the target encoder and Qs (tau every update_freq calls); lerobot-train calls it per optimizer step."""
        self.num_updates += 1
        if int(self.num_updates) % self.config.update_freq == 0:
            self.model_target.ema_(self.model, self.config.tau)

    def sync_target(self) -> None:
        """Hard copy online -> target (e.g. after BC pretraining)."""
        self.model_target.copy_(self.model)

    @property
    def use_bf16(self) -> bool:
        """bf16_autocast as it runs here: fp32 where the device has no native bf16 (precision.py)."""
        return resolve_bf16(self.config.bf16_autocast, next(self.parameters()).device.type)

    def _autocast(self):
        device = next(self.parameters()).device.type
        return torch.autocast(device_type=device, dtype=torch.bfloat16, enabled=self.use_bf16)

    # ---------------------------------------------------------------- observations
    def _frame(self, batch: dict[str, Tensor], copy: bool = True) -> Tensor:
        """Concatenate the cameras of one time step: (..., 3 * n_cameras, h, w). copy=False may return the batch's
        own tensor (training windows, read once by the stacking); the acting frame queue keeps copies."""
        if not copy and len(self.camera_keys) == 1:
            return batch[self.camera_keys[0]]
        return torch.cat([batch[k] for k in self.camera_keys], dim=-3)

    def _stack_window(
        self, batch: dict[str, Tensor], pad: int = 0, n_stacks: int | None = None
    ) -> tuple[Tensor, Tensor | None]:
        """(B, T, ...) windows -> frame stacks (B, n, C, h, w), randomly shifted by up to `pad` px (one shift per
        sample and stack), and states (B, n, S); n = T - frame_stack + 1 unless given. State-only: (None, states)."""
        fs = self.config.frame_stack
        if not self.camera_keys:
            state = batch[self.state_key]
            state = state[:, None] if state.ndim == 2 else state
            return None, state if n_stacks is None else state[:, :n_stacks]
        frames = self._frame(batch, copy=False)
        if frames.ndim == 4:
            frames = frames[:, None]
        if frames.shape[1] < fs:
            raise ValueError(f"Observation window of {frames.shape[1]} frames is shorter than frame_stack={fs}.")
        available = frames.shape[1] - fs + 1
        n_stacks = available if n_stacks is None else min(n_stacks, available)
        goal = None
        if self.config.use_goal_image:
            goal = batch[self.config.goal_image_key]
            goal = goal[:, None] if goal.ndim == 4 else goal
        # bf16: cast while padding (halves the memory traffic of stacking and shifting); channels_last: build the
        # stacks NHWC right away instead of converting each encoder input.
        stacks = shifted_stacks(
            frames,
            fs,
            pad,
            goal=goal,
            n_stacks=n_stacks,
            dtype=torch.bfloat16 if self.use_bf16 else None,
            channels_last=self.config.channels_last,
            workspace=self._stack_workspace,
        )
        state = None
        if self.state_key is not None:
            state = batch[self.state_key]
            state = state[:, None] if state.ndim == 2 else state
            first = self.config.window.index(0)  # o_0's state: the last frame of its stack
            state = state[:, first : first + stacks.shape[1]]
        return stacks, state

    def _encode_single(self, batch: dict[str, Tensor]) -> Tensor:
        if not self.camera_keys:
            return self.model.encode(None, batch[self.state_key])
        frame = self._frame(batch)
        if len(self._frames) == 0 or self._frames[-1].shape != frame.shape:
            self.reset()
            for _ in range(self.config.frame_stack):
                self._frames.append(frame)
        else:
            self._frames.append(frame)
        image = torch.cat(list(self._frames), dim=1)
        if self.config.use_goal_image:
            image = torch.cat([image, batch[self.config.goal_image_key]], dim=1)
        state = batch[self.state_key] if self.state_key is not None else None
        return self.model.encode(image, state)

    # ---------------------------------------------------------------- acting
    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], use_prior: bool | None = None, std: float | None = None):
        """One action (B, A) in [-1, 1] for single-step observations. See the module docstring for the modes."""
        with self._autocast():
            z = self._encode_single(batch)
            if use_prior or (use_prior is None and not self.config.use_mpc):
                action = self.model.pi(z, self._prior_noise(std), self.config.prior_noise_clip)
            else:
                action, self._prev_mean = plan(self.model, z, self.config, self.plan_horizon, self.plan_std_floor,
                                               prev_mean=self._prev_mean, explore=self.training)
        return action.float().clamp(-1.0, 1.0)

    def _prior_noise(self, std: float | None) -> float:
        """Noise std of the prior's action: the caller's, else pi's own (prior_std, None = min_std) in train mode and
        none in eval mode."""
        if std is not None:
            return std
        if not self.training:
            return 0.0
        return self.config.min_std if self.config.prior_std is None else self.config.prior_std

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 1, A): TD-MPC replans every step, so the chunk is the next action (advances the frame queue)."""
        return self.select_action(batch, **kwargs)[:, None]

    # ---------------------------------------------------------------- training
    def forward(self, batch: dict[str, Tensor], defer_pi: bool = False,
                check_finite: bool = True) -> tuple[Tensor, dict[str, float]]:
        """The phase's loss and its terms. defer_pi (tdmpc phase): the model loss only; the policy loss follows
        with `deferred_pi_loss()` after the model's optimizer step (config.separate_pi_update, TD-MPC's order).
        check_finite: a NaN/inf loss raises NonFiniteLossError before anyone steps on it (lerobot-train's loop has
        no such guard and would write non-finite checkpoints)."""
        loss, info = self._loss(batch, defer_pi)
        if check_finite and not torch.isfinite(loss.detach()).all():
            bad = ", ".join(f"{k}={v}" for k, v in info.items() if v != v or abs(v) == float("inf"))
            raise NonFiniteLossError(
                f"gcvrl_tdmpc: non-finite loss ({bad or info}) in the {self.config.phase} phase at update "
                f"{int(self.num_updates) + 1}; stopped before the optimizer step. Check the batch (actions, rewards, "
                "states: NaN/inf in the dataset?) or lower --policy.optimizer_lr.")
        return loss, info

    def _loss(self, batch: dict[str, Tensor], defer_pi: bool) -> tuple[Tensor, dict[str, float]]:
        cfg = self.config
        pad = shift_pad(self.image_size, cfg.random_shift_ratio)  # 0 without images
        actions = batch[ACTION]
        actions = actions[:, None] if actions.ndim == 2 else actions
        with self._autocast():
            if cfg.phase == "bc":
                self.td_priority = None
                obs, state = self._stack_window(batch, pad, n_stacks=1)
                loss = losses.bc_loss(
                    self.model, None if obs is None else obs[:, 0], None if state is None else state[:, 0],
                    actions[:, 0].float()
                )
                return loss, {"bc": loss.item(), "total": loss.item()}

            obs, state = self._stack_window(batch, pad, n_stacks=actions.shape[1] + 1)
            horizon = min(actions.shape[1], (state if obs is None else obs).shape[1] - 1)
            if horizon < 1:
                raise ValueError("The tdmpc phase needs observation windows of frame_stack + H frames, H >= 1.")
            rewards = batch[REWARD]
            rewards = rewards[:, None] if rewards.ndim == 1 else rewards
            mask = self._valid_mask(batch, horizon)
            loss, terms, self.td_priority = losses.tdmpc_loss(
                self.model,
                self.model_target,
                None if obs is None else obs[:, : horizon + 1],
                None if state is None else state[:, : horizon + 1],
                actions[:, :horizon].float(),
                rewards[:, :horizon].float(),
                mask,
                cfg,
                batch.get(PER_WEIGHT_KEY),
                include_pi=not defer_pi,
            )
        self._pi_inputs = terms.pop("pi_inputs", None)
        info = {k: float(v) for k, v in terms.items()}
        info["total"] = float(loss.detach())
        return loss, info

    def deferred_pi_loss(self) -> Tensor:
        """The policy loss of the last forward(defer_pi=True)'s latents, against Q as it is now (after the step)."""
        if self._pi_inputs is None:
            raise RuntimeError("deferred_pi_loss() needs a forward(batch, defer_pi=True) in the tdmpc phase first.")
        zs, z_mask = self._pi_inputs
        self._pi_inputs = None
        with self._autocast():
            return self.config.pi_coef * losses.policy_loss(self.model, zs, z_mask, self.config)

    def _valid_mask(self, batch: dict[str, Tensor], horizon: int) -> Tensor:
        """(B, H) 1 while a_t, r_t and o_{t+1} are real (not padding past the episode end)."""
        b = batch[ACTION].shape[0]
        valid = torch.ones(b, horizon, dtype=torch.bool, device=batch[ACTION].device)
        for key in (f"{ACTION}_is_pad", f"{REWARD}_is_pad"):
            if key in batch:
                valid &= ~batch[key][:, :horizon].bool()
        obs_pad_key = f"{self.camera_keys[0] if self.camera_keys else self.state_key}_is_pad"
        if obs_pad_key in batch:
            first = self.config.window.index(1)  # o_1 .. o_H
            valid &= ~batch[obs_pad_key][:, first : first + horizon].bool()
        return valid.long().cumprod(dim=1).bool()

"""Config of `lerobot-gcvrl-train`: LeRobot's TrainPipelineConfig plus the online phase (`--online.*`).

Defaults are the paper scale (100K agent steps, MoDem's Adroit settings) of configuration (d): BC pre-training,
VIP + sparse rewards, balanced sampling. The five configurations of Fig. 3 are JSON files in configs/.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from lerobot.configs.default import DatasetConfig
from lerobot.configs.train import TrainPipelineConfig

from lerobot_gcvrl.errors import GCVRLInputError
from lerobot_gcvrl.online.buffer import Prioritized
from lerobot_gcvrl.online.mixer import SCHEDULES, DemoShareSchedule

VIP_MODES = ("value", "delta")
ORACLE_TRANSFORMS = ("linear", "symlog")


@dataclass
class OnlineConfig:
    # Interaction budget in agent steps (after action repeat 2), as the paper's 100K. 0 = a BC-only run: phase 1,
    # the BC policy's eval and its checkpoint, no interaction.
    agent_steps: int = 100_000
    # --- Phase 1: BC pre-training on the demos -------------------------------------------------------------
    bc_pretrain: bool = True  # BC pre-training of pi on the demos first; (a) is the only configuration without it
    bc_steps: int | None = None  # BC gradient steps; None = 2 x demos x episode length (MoDem: door 1000)
    # MoDem's separate BC optimizer: phase 2 starts from a fresh Adam state. false = one Adam for both phases, so
    # BC's moments of the encoder and pi carry into phase 2 (beta2 0.999: they fade over ~1K updates).
    separate_bc_optimizer: bool = False
    # Seeding: the first seed_steps agent steps act with the BC prior + N(0, seed_noise_std) (uniform random
    # actions without BC); then seed_steps updates at once. 0 = no seeding: the first episode already plans.
    seed_steps: int = 5_000
    # Std of the seeding actions' Gaussian noise around pi(z); None = the policy's prior noise (policy.prior_std,
    # itself None = policy.min_std, MoDem's 0.05).
    seed_noise_std: float | None = None
    # --- Phase 2: interactive TD-MPC -------------------------------------------------------------------------
    utd: float = 1.0  # updates per agent step, done after each episode (MoDem: episode_length per episode)
    # --- Rewards of every transition: r = vip_weight * r_vip + sparse_weight * r_sparse ----------------------
    use_vip_reward: bool = True  # add the VIP reward r_vip (needs vip_path)
    vip_weight: float = 1.0  # weight of r_vip in r
    use_sparse_reward: bool = True  # add the env's sparse reward r_sparse (0 on success, -1 otherwise)
    sparse_weight: float = 1.0  # weight of r_sparse in r
    vip_path: str | None = None  # VIP weights: local checkpoint (official .pt or ours), official URL or hub repo id
    vip_mode: str = "value"  # "value": V(s_t+1; g); "delta": V(s_t+1; g) - V(s_t; g)
    # Scale of r_vip. None = automatic: 1 / (range of V over the demo frames), so VIP rewards are O(1) like the
    # sparse reward whatever the embedding's scale.
    vip_scale: float | None = None
    vip_batch_size: int = 64  # frames per VIP embedding call
    # Diagnostic, not the method: train on the simulator's hand-written dense reward with its door/hammer palm-term
    # sign corrected (info["oracle_reward"]) in place of VIP, to tell "the learner cannot learn at this budget" from
    # "the reward is too weak": with (d)'s other settings it is the ceiling of what a perfect reward buys. Demo
    # transitions get it by replaying their stored sim states; the sparse reward may be added (use_sparse_reward).
    oracle_dense_reward: bool = False
    # Scale of the oracle reward. None = automatic: 1 / (range of the oracle reward over the demo transitions), as
    # vip_scale does for VIP. Over the shipped demos the raw reward spans -0.6..+40 per step on door, -3.2..+204 on
    # hammer (scales 0.025, 0.0048); unscaled, the twin Q grew to ~940 (door) and ~1600 (hammer) by 10K steps, with
    # value losses of 10^3 swamping the model's other terms: no fair ceiling.
    oracle_scale: float | None = None
    # Per-step transform of the oracle reward before its scale. "linear": as is. "symlog": sign(r) log(1 + |r|)
    # (TD-MPC2's squashing of rewards of any magnitude). Door/hammer's rewards add +2..+10 per substep (door) and up
    # to +200 per step (hammer) once the object moves, so with "linear" the range is those bonuses and the approach
    # shaping (-0.6..0 door, -3..0 hammer) ends up at 1-2 percent of it: ~0.01 per step beside the sparse -1,
    # invisible to the learner. symlog keeps the order of every reward and lifts the approach to ~30 percent of the
    # range.
    oracle_transform: str = "linear"
    # --- Balanced sampling ----------------------------------------------------------------------------------
    demo_schedule: str = "linear"  # demo share of each batch: none (a-c) | fixed (RLPD 0.5) | linear (MoDem)
    demo_share_start: float = 0.75  # demo share at agent step 0 (the constant share of "fixed")
    demo_share_end: float = 0.25  # demo share from demo_share_steps on ("linear" only)
    demo_share_steps: int = 50_000  # agent steps over which "linear" goes from start to end
    # Inside each buffer: windows drawn uniformly (false) or by their last TD error (true: TD-MPC and MoDem's PER,
    # per_alpha 0.6, per_beta 0.4, on the demo and the online buffer; phase 1 stays uniform). Default false so that
    # runs started before it resume unchanged.
    prioritized_replay: bool = False
    per_alpha: float = 0.6  # priority exponent (0 = uniform)
    per_beta: float = 0.4  # importance-weight exponent (0 = no correction)
    # --- Buffer ----------------------------------------------------------------------------------------------
    buffer_capacity: int | None = None  # online buffer size in agent steps; None = agent_steps (nothing is evicted)
    # --- Eval, logs, checkpoints (all in agent steps; eval and checkpoints happen at episode ends) ----------
    eval_freq: int = 5_000  # evaluate every eval_freq agent steps (and at the end; after phase 1 the BC policy)
    eval_episodes: int = 10  # episodes per eval
    eval_videos: int = 2  # mp4s per eval (policy view | goal image)
    eval_video_size: int = 224  # px of eval videos (rendered from the same states, whatever the policy's view)
    # Eval episodes planned at once as one batch (one env each); 0 = all eval_episodes at once, 1 = one by one.
    eval_batch: int = 0
    eval_seed: int = 100_000  # eval episodes use seeds eval_seed + i, never seen in training
    save_freq: int = 10_000  # checkpoint every save_freq agent steps (and at the end); checkpoints/last = newest
    save_buffer: bool = True  # keep the online buffer in checkpoints, so --resume continues with it
    # Also checkpoint when this many minutes of wall clock have passed since the last checkpoint (null: steps only), so
    # a killed run loses at most about that much on a slow machine; checkpoints do not change what is learned.
    save_every_min: float | None = None
    # Only the newest keep_buffers checkpoints keep their online buffer (the newest to resume, the one before it in
    # case the newest is damaged); older ones keep weights, optimizer and loop state (lerobot-eval loads them) but
    # cannot be resumed. Each buffer holds every frame so far: at paper scale (224 px, 100K steps) up to 15 GB, so
    # keeping all ten would take ~80 GB per run. None keeps every buffer.
    keep_buffers: int | None = 2

    def __post_init__(self):
        if self.demo_schedule not in SCHEDULES:
            raise ValueError(f"Unknown online.demo_schedule {self.demo_schedule!r}; choose one of {list(SCHEDULES)}.")
        if self.vip_mode not in VIP_MODES:
            raise ValueError(f"Unknown online.vip_mode {self.vip_mode!r}; choose one of {list(VIP_MODES)}.")
        for name in ("eval_freq", "save_freq", "eval_episodes", "vip_batch_size", "eval_video_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"online.{name} must be >= 1, got {getattr(self, name)}.")
        if self.save_every_min is not None and not self.save_every_min > 0:
            raise ValueError(f"online.save_every_min must be > 0 (or null for step-based checkpoints only), got "
                             f"{self.save_every_min}.")
        if self.eval_batch < 0:
            raise ValueError(f"online.eval_batch must be >= 0 (0 = all eval episodes at once), got {self.eval_batch}.")
        if self.seed_steps < 0 or self.utd < 0:
            raise ValueError("online.seed_steps and online.utd must be >= 0.")
        if not (self.use_vip_reward or self.use_sparse_reward or self.oracle_dense_reward):
            raise ValueError("At least one of online.use_vip_reward and online.use_sparse_reward must be on.")
        for name in ("vip_scale", "oracle_scale"):
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise ValueError(f"online.{name} must be > 0 (or null for the automatic scale), got "
                                 f"{getattr(self, name)}.")
        if self.oracle_transform not in ORACLE_TRANSFORMS:
            raise ValueError(f"Unknown online.oracle_transform {self.oracle_transform!r}; choose one of "
                             f"{list(ORACLE_TRANSFORMS)}.")
        if self.oracle_dense_reward and self.use_vip_reward:
            raise ValueError("online.oracle_dense_reward=true (a diagnostic) replaces the VIP reward: set "
                             "online.use_vip_reward=false (use_sparse_reward may stay on, as in (d)).")
        if self.keep_buffers is not None and self.keep_buffers < 1:
            raise ValueError(f"online.keep_buffers must be >= 1 (or null to keep every checkpoint's buffer), got "
                             f"{self.keep_buffers}: the newest checkpoint needs its buffer to resume.")
        for name in ("per_alpha", "per_beta"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"online.{name} must be in [0, 1], got {getattr(self, name)}.")
        self.schedule()  # validates the shares

    def prioritized(self) -> Prioritized | None:
        return Prioritized(self.per_alpha, self.per_beta) if self.prioritized_replay else None

    def schedule(self) -> DemoShareSchedule:
        return DemoShareSchedule(self.demo_schedule, self.demo_share_start, self.demo_share_end,
                                 self.demo_share_steps)

    @property
    def uses_demos_online(self) -> bool:
        return self.demo_schedule != "none"


ENV_TYPES = ("gcvrl_adroit", "dmc")


def check_paths_are_utf8(paths: dict | None = None, resume: bool | None = None) -> None:
    """safetensors opens files by UTF-8 path only: a run under a non-UTF-8 folder name (b'run_\\xff') trains and
    writes its checkpoints, but no resume could read them back (and draccus cannot even parse such a --config_path).
    Refused before anything is parsed or written; paths=None: --output_dir and --config_path on the command line."""
    from lerobot.configs import parser

    if paths is None:
        paths = {f"--{flag}": parser.parse_arg(flag) for flag in ("output_dir", "config_path")}
    if resume is None:
        resume = str(parser.parse_arg("resume")).lower() in ("true", "1", "yes")
    for flag, path in paths.items():
        text = str(Path(path).absolute()) if path else ""
        try:
            text.encode("utf-8")
        except UnicodeEncodeError:
            shown = os.fsencode(text).decode("utf-8", "backslashreplace")
            fix = ("Rename the run folder (mv) to a UTF-8 name and resume from the renamed one (a run resumes in the "
                   "folder its checkpoint is in)" if resume else "Give --output_dir a UTF-8 name")
            raise GCVRLInputError(f"{flag} {shown} is not valid UTF-8: the checkpoints (safetensors) cannot be opened "
                                  f"under such a path, so the run could never resume. {fix}.") from None


@dataclass(kw_only=True)
class GCVRLTrainConfig(TrainPipelineConfig):
    # The demos (LeRobotDataset). None: no demos, for runs without BC and without demos in the batches (e.g.
    # configuration (a) on a DMControl task).
    dataset: DatasetConfig | None = None
    online: OnlineConfig = field(default_factory=OnlineConfig)
    num_threads: int = 1  # torch intra-op threads (1 per process is fastest on a 2-core machine)

    def validate(self) -> None:
        self._check_paths_are_utf8()  # first: LeRobot's validate() below re-parses the checkpoint's config by path
        out = Path(self.output_dir) if self.output_dir else None
        if not self.resume and out is not None and out.is_dir() and (out / "checkpoints").exists():
            raise GCVRLInputError(
                f"{out} holds a run with checkpoints: resume it with --config_path "
                f"{out}/checkpoints/last/pretrained_model/train_config.json --resume=true, or give another "
                "--output_dir.")
        # A folder without checkpoints (empty, a mount point or a symlink, or left by a run killed before its first
        # checkpoint) is used as it is (loop.train sets its old files aside): LeRobot's validate() would refuse
        # any existing folder, so it does not see this one. It also reads dataset.repo_id / eval_split: a stand-in.
        reuse = not self.resume and out is not None and out.is_dir()
        saved = self.dataset, self.output_dir
        self.dataset = self.dataset if self.dataset is not None else SimpleNamespace(repo_id=None, eval_split=0.0)
        self.output_dir = None if reuse else self.output_dir
        try:
            super().validate()
        finally:
            self.dataset = saved[0]
            if reuse:
                self.output_dir = saved[1]
        if self.resume and self.checkpoint_path is not None:
            self._resume_in_the_checkpoints_run()
        if self.env is None or self.env.type not in ENV_TYPES:
            raise GCVRLInputError(f"lerobot-gcvrl-train needs --env.type= one of {list(ENV_TYPES)} (the env it "
                                  "interacts with).")
        oc = self.online
        self._check_sizes()
        needs = [name for name, on in (
            ("online.bc_pretrain", oc.bc_pretrain),
            (f"online.demo_schedule={oc.demo_schedule}", oc.uses_demos_online),
            ("the VIP reward's automatic scale", oc.use_vip_reward and oc.vip_scale is None),
            ("the oracle's automatic scale", oc.oracle_dense_reward and oc.oracle_scale is None)) if on]
        if self.dataset is None and needs:
            raise GCVRLInputError(f"No --dataset.repo_id given, but {', '.join(needs)} needs the demos: give the "
                                  "dataset, or turn them off (online.bc_pretrain=false online.demo_schedule=none).")
        if self.policy is None or self.policy.type != "gcvrl_tdmpc":
            raise GCVRLInputError("lerobot-gcvrl-train trains --policy.type=gcvrl_tdmpc.")
        if self.online.use_vip_reward and not self.online.vip_path:
            raise GCVRLInputError("online.use_vip_reward=true needs online.vip_path (VIP weights; see "
                                  "`lerobot-gcvrl-train-vip` to train in-domain weights offline).")
        if self.online.use_vip_reward:
            self._check_vip_weights_exist()

    def _check_vip_weights_exist(self) -> None:
        """The VIP configs ((c), (d)) read in-domain weights from outputs/vip/<task>, which a fresh checkout does not
        have: say how to make them before anything runs (otherwise: after the dataset and env are loaded)."""
        text = str(self.online.vip_path)
        hub_id = (text.count("/") == 1 and not text.startswith((".", "/", "~"))
                  and not text.endswith((".pt", ".safetensors")))  # as load_vip_encoder tells them apart
        if Path(text).expanduser().exists() or text in ("official", "resnet50") or text.startswith("random") or hub_id:
            return
        demos = self.dataset.root if self.dataset is not None and self.dataset.root else "<the demos' dataset folder>"
        raise GCVRLInputError(
            f"online.vip_path={text} does not exist: this configuration's VIP reward needs in-domain VIP weights "
            f"there. Train them first: lerobot-gcvrl-train-vip --dataset {demos} --output-dir {text} (a few minutes "
            "on 2 cores), or pass --online.vip_path=official (the released ResNet-50 weights; downloaded once).")

    def _resume_in_the_checkpoints_run(self) -> None:
        """--resume continues the run the checkpoint belongs to (<run>/checkpoints/<step>), not the output_dir its
        train_config.json names (another folder when the run was copied or moved); an explicit different
        --output_dir is refused, naming both."""
        from lerobot.configs import parser

        if not (Path(self.checkpoint_path) / "pretrained_model").is_dir():  # --config_path is no checkpoint's
            out = Path(self.output_dir)
            has = (out / "checkpoints").is_dir() and any((out / "checkpoints").iterdir())
            raise GCVRLInputError(
                f"--resume=true needs --config_path <run>/checkpoints/<step or last>/pretrained_model/"
                f"train_config.json; {parser.parse_arg('config_path')} is not in a checkpoint. "
                + (f"{out} has checkpoints: pass {out}/checkpoints/last/pretrained_model/train_config.json."
                   if has else f"{out} has no checkpoint (a start killed before its first one?): run the same "
                   "command without --resume=true to start over there (its files are set aside, nothing is lost)."))
        run_dir = Path(self.checkpoint_path).absolute().parent.parent
        if Path(self.output_dir).resolve() == run_dir.resolve():
            return
        if parser.parse_arg("output_dir"):
            raise GCVRLInputError(f"--resume=true with the checkpoint {self.checkpoint_path} of the run {run_dir}, "
                                  f"but --output_dir {self.output_dir}: a run resumes in its own folder. Leave "
                                  "--output_dir out, or copy the run there first.")
        print(f"resuming the run in {run_dir} (the checkpoint's; its train_config.json names {self.output_dir})")
        self.output_dir = run_dir

    def _check_paths_are_utf8(self) -> None:
        check_paths_are_utf8({"--output_dir": self.output_dir}, self.resume)  # also one from a config file

    def _check_sizes(self) -> None:
        """Sizes that would otherwise fail only after an episode was collected (or silently do nothing)."""
        oc = self.online
        if self.batch_size < 1:
            raise GCVRLInputError(f"batch_size must be >= 1, got {self.batch_size}.")
        if oc.agent_steps < 0 or (oc.agent_steps == 0 and not oc.bc_pretrain):
            raise GCVRLInputError(f"online.agent_steps must be >= 1, or 0 for a BC-only run (with online.bc_pretrain="
                                  f"true), got {oc.agent_steps} (bc_pretrain={oc.bc_pretrain}).")
        if oc.bc_steps is not None and oc.bc_steps < (1 if oc.bc_pretrain else 0):
            raise GCVRLInputError(f"online.bc_steps must be >= 1 with online.bc_pretrain=true (or null for the default "
                             f"2 x demos x episode length), got {oc.bc_steps}.")
        episode_length = getattr(self.env, "episode_length", None)
        if oc.buffer_capacity is not None and episode_length and oc.buffer_capacity < episode_length:
            raise GCVRLInputError(f"online.buffer_capacity={oc.buffer_capacity} cannot hold one episode of "
                             f"{episode_length} agent steps (--env.episode_length); give >= {episode_length} or null "
                             "(= online.agent_steps, nothing evicted).")

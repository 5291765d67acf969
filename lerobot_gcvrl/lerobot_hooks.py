"""Our input checks inside LeRobot's own `lerobot-train` and `lerobot-eval` (validation.py holds the checks).

LeRobot 0.6.1 gives a plugin no hook that sees the dataset, the env and the policy together: the policy config's
get_optimizer_preset() (the last plugin code before lerobot-train opens the dataset) and the env config's
get_env_processors() (called by make_env_pre_post_processors(env_cfg, policy_cfg) once the policy is made, before
the first rollout or training step) take no argument. Only the pipeline configs hold all three, so importing the
plugin wraps their own validation (`install`):

- after TrainPipelineConfig.validate(), for a gcvrl_tdmpc policy: the local dataset (before LeRobot opens it, which
  offline ends in OfflineModeIsEnabled and for a damaged file in a decoder error naming no file) and its features
  against --env (a wrong task or image size otherwise fails at the first env eval, after a checkpoint is written);
- after TrainPipelineConfig.validate() and EvalPipelineConfig.__post_init__(): the gcvrl_adroit env config is
  handed the policy config it will serve, which its get_env_processors() checks (envs/configs.py).

lerobot-gcvrl-train (whose config is a TrainPipelineConfig with `online`) runs these checks itself, also on resume.
"""

from __future__ import annotations

import functools
import sys

from lerobot.configs.train import TrainPipelineConfig

from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig
from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig
from lerobot_gcvrl.validation import check_dataset_matches_env, check_dataset_root


def serve_policy(cfg) -> None:
    """Hand a pipeline config's gcvrl_adroit env the policy config that LeRobot makes the policy from and passes to
    make_env_pre_post_processors (the same object, filled in by make_policy)."""
    if isinstance(cfg.env, GCVRLAdroitEnvConfig) and not hasattr(cfg, "online"):
        cfg.env.served_policy = cfg.policy


def check_train_pipeline(cfg: TrainPipelineConfig) -> None:
    """lerobot-train's dataset checks, where LeRobot takes our policy's optimizer preset (a fresh run, not a
    resume, with use_policy_training_preset)."""
    serve_policy(cfg)
    policy_cfg = cfg.trainable_config
    if not isinstance(policy_cfg, GCVRLTDMPCConfig) or not cfg.use_policy_training_preset or cfg.resume:
        return
    if hasattr(cfg, "online") or cfg.dataset is None or isinstance(cfg.dataset.repo_id, list):
        return
    info = check_dataset_root(cfg.dataset.root, cfg.dataset.repo_id)
    if info is not None and isinstance(cfg.env, GCVRLAdroitEnvConfig):
        # Without explicit input_features the policy is built from the dataset's images, so they must fit the env.
        check_dataset_matches_env(cfg.dataset.root, cfg.env, info, check_images=not policy_cfg.input_features)


def _run_after(cls, name: str, check) -> None:
    """cls.<name>(self) runs as before, then check(self); installed once."""
    method = getattr(cls, name)
    if getattr(method, "_gcvrl_check", None) is check:
        return

    @functools.wraps(method)
    def then_check(self, *args, **kwargs):
        result = method(self, *args, **kwargs)
        check(self)
        return result

    then_check._gcvrl_check = check
    setattr(cls, name, then_check)


def install() -> None:
    _run_after(TrainPipelineConfig, "validate", check_train_pipeline)
    # lerobot.configs.eval imports all of lerobot.policies (~2 s): wrapped only where it is loaded already, as in
    # lerobot-eval, whose module imports it before it imports plugins.
    eval_configs = sys.modules.get("lerobot.configs.eval")
    if eval_configs is not None:
        _run_after(eval_configs.EvalPipelineConfig, "__post_init__", serve_policy)

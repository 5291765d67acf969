"""`lerobot-gcvrl-eval`: success rate, per-episode JSON and videos (policy view | goal image) of a checkpoint.

    lerobot-gcvrl-eval --policy.path=<run>/checkpoints/last/pretrained_model --env.task=door --episodes=20

Writes <output_dir>/eval_info.json ({success_rate, avg_return, episodes: [{seed, success, return, length,
first_success_step, video}]}) and <output_dir>/videos/eval_episode_<i>.mp4. The env options are the
`gcvrl_adroit` ones (`--env.image_size`, `--env.camera`, ...): each one not given on the command line is the
checkpoint's (its train_config.json, or ship_info.json for a shipped policy), and the options taken and those
overridden are printed. They must match what the policy was trained on.
`lerobot-eval --policy.path=... --env.type=gcvrl_adroit --env.task=door` works on the same checkpoints too
(LeRobot's metrics and camera-only videos).
"""

import dataclasses
import datetime as dt
import json
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import torch
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies import make_policy, make_pre_post_processors
from lerobot.utils.utils import init_logging

import lerobot_gcvrl  # noqa: F401
from lerobot_gcvrl.cli import run_cli
from lerobot_gcvrl.envs import configs as _env_configs
from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig
from lerobot_gcvrl.errors import DamagedCheckpointError, GCVRLInputError
from lerobot_gcvrl.online.rollout import PolicyActor, evaluate
from lerobot_gcvrl.validation import check_policy_matches_env

# What a checkpoint's env options can set (the rest are derived: features, fps).
ENV_FROM_CHECKPOINT = ("task", "image_size", "camera", "action_repeat", "episode_length", "success_threshold",
                       "hide_target", "render_size", "goal_image")


def policy_folder(policy_path: str) -> Path:
    """--policy.path as the folder holding config.json: a checkpoint step folder means its pretrained_model/."""
    path = Path(policy_path)
    if not path.exists():
        raise GCVRLInputError(f"--policy.path {path} does not exist.")
    if (path / "config.json").is_file():
        return path
    if (path / "pretrained_model" / "config.json").is_file():
        print(f"--policy.path {path} is a checkpoint step folder: evaluating its pretrained_model/")
        return path / "pretrained_model"
    if path.parent.name == "checkpoints" or (path / "training_state").is_dir():
        raise GCVRLInputError(f"{path} is a checkpoint folder without pretrained_model/config.json (incomplete or "
                              f"partly deleted). Evaluate another checkpoint in {path.parent}.")
    raise GCVRLInputError(f"--policy.path {path} holds no config.json: give a policy folder "
                          "(<run>/checkpoints/<step>/pretrained_model, or policies/<name>).")


def checkpoint_env_options(policy_dir: Path) -> tuple[dict, Path | None]:
    """The gcvrl_adroit env options the policy was trained with (train_config.json) or shipped with
    (ship_info.json), and the file they come from."""
    for name in ("train_config.json", "ship_info.json"):
        path = policy_dir / name
        if not path.is_file():
            continue
        try:
            env = json.loads(path.read_text()).get("env") or {}
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DamagedCheckpointError(path, f"not valid JSON ({exc}).") from exc
        if env.get("type", "gcvrl_adroit") != "gcvrl_adroit":  # e.g. a dmc run: nothing this CLI can take
            return {}, path
        return {k: env[k] for k in ENV_FROM_CHECKPOINT if k in env}, path
    return {}, None


def env_with_checkpoint_defaults(env: GCVRLAdroitEnvConfig, policy_dir: Path) -> GCVRLAdroitEnvConfig:
    """The checkpoint's env options where no --env.* flag gave one; prints what was taken and what was overridden."""
    saved, source = checkpoint_env_options(policy_dir)
    given = {arg.split("=", 1)[0].removeprefix("--") for arg in parser.get_cli_overrides("env") or []}
    if saved.get("goal_image") and not Path(saved["goal_image"]).is_file():
        print(f"{source}: its goal image {saved['goal_image']} is not here; rendering each episode's goal instead")
        saved.pop("goal_image")
    taken = {k: v for k, v in saved.items() if k not in given and getattr(env, k) != v}
    overridden = {k: v for k, v in saved.items() if k in given and getattr(env, k) != v}
    if taken:
        print(f"env options from {source}: {' '.join(f'--env.{k}={v}' for k, v in taken.items())}")
        env = dataclasses.replace(env, **taken)  # __post_init__ again: features follow image_size and task
    if overridden:
        print("overridden on the command line: " + ", ".join(f"--env.{k}={getattr(env, k)} (checkpoint: {v})"
                                                            for k, v in overridden.items()))
    return env


@dataclass
class GCVRLEvalConfig:
    env: GCVRLAdroitEnvConfig = field(default_factory=GCVRLAdroitEnvConfig)
    policy: PreTrainedConfig | None = None  # from --policy.path
    episodes: int = 10
    seed: int = 100_000  # episode i uses seed + i (the training loop's eval seeds)
    videos: int = 3  # episodes recorded as mp4
    output_dir: Path | None = None
    num_threads: int = 1

    def __post_init__(self):
        policy_path = parser.get_path_arg("policy")
        if not policy_path:
            raise GCVRLInputError("Give the checkpoint to evaluate with --policy.path=<...>/pretrained_model.")
        policy_dir = policy_folder(policy_path)
        overrides = parser.get_cli_overrides("policy") or []
        self.policy = PreTrainedConfig.from_pretrained(policy_dir, cli_overrides=overrides)
        self.policy.pretrained_path = policy_dir
        self.env = env_with_checkpoint_defaults(self.env, policy_dir)
        if self.episodes < 1:
            raise GCVRLInputError(f"--episodes must be >= 1, got {self.episodes}.")
        if self.output_dir is None:
            self.output_dir = Path("outputs/eval") / f"{dt.datetime.now():%Y-%m-%d/%H-%M-%S}_{self.env.task}"

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


@parser.wrap()
def eval_cli(cfg: GCVRLEvalConfig) -> dict:
    torch.set_num_threads(cfg.num_threads)
    check_policy_matches_env(cfg.policy, cfg.env, f"The policy {cfg.policy.pretrained_path}")
    policy = make_policy(cfg.policy, env_cfg=cfg.env)
    pre, post = make_pre_post_processors(cfg.policy, pretrained_path=cfg.policy.pretrained_path)
    env = gym.make(cfg.env.gym_id, disable_env_checker=True, **cfg.env.gym_kwargs)
    result = evaluate(env, PolicyActor(policy, pre, post), cfg.episodes, cfg.seed, cfg.output_dir, cfg.videos)
    env.close()
    print(json.dumps({k: result[k] for k in ("success_rate", "avg_return", "n_episodes", "videos")}, indent=2))
    print(f"eval_info.json and videos in {cfg.output_dir}")
    return result


def main() -> None:
    init_logging()
    _env_configs.LOG_INVALID = False  # GCVRLEvalConfig.env is no union: draccus keeps the reason, printed once
    run_cli("lerobot-gcvrl-eval", eval_cli)


if __name__ == "__main__":
    main()

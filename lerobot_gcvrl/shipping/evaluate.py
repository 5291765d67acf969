"""The shipped copy's evaluation: lerobot-gcvrl-eval's loading and rollout code on held-out seeds."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import torch
from lerobot.configs.policies import PreTrainedConfig

from lerobot_gcvrl.online.rollout import PolicyActor, evaluate
from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import resolve_bf16
from lerobot_gcvrl.shipping.source import env_config

# Held-out eval seeds 200000 + i: training episodes use seeds seed * 1000003 + i and the training loop's evals
# 100000 + i, so neither picked the checkpoint.
HELD_OUT_SEED = 200_000


def eval_precision(folder: Path, device: str | None = None) -> str:
    """What the policy in `folder` computes in when evaluated here: 'bf16' where its bf16_autocast is on and this
    device runs bf16 natively (R's and Q's last layers stay fp32 where fp32_value_out), else 'fp32'."""
    cfg = json.loads((Path(folder) / "config.json").read_text())
    device_type = (device or cfg.get("device") or "cpu").split(":")[0]
    if not resolve_bf16(bool(cfg.get("bf16_autocast")), device_type):
        return "fp32"
    return "bf16" if cfg.get("fp32_value_out", True) else "bf16, R and Q out bf16"


def evaluate_folder(folder: Path, train_cfg: dict, episodes: int, seed: int, eval_dir: Path, videos: int,
                    video_size: int, batch: int, device: str | None = None, fp32: bool = False) -> dict:
    """lerobot-gcvrl-eval's evaluation of the policy in `folder` (same loading, same rollout code), with episodes
    planned `batch` at a time and torch seeded, so the same call gives the same numbers. `fp32`: with bf16
    autocast off, as a CPU without native bf16 runs it."""
    # lazy: lerobot.policies (every LeRobot policy) takes ~0.5 s to import; needed once the folder is copied
    from lerobot.policies import make_policy, make_pre_post_processors

    overrides = ([f"--device={device}"] if device else []) + (["--bf16_autocast=false"] if fp32 else [])
    policy_cfg = PreTrainedConfig.from_pretrained(folder, cli_overrides=overrides)
    policy_cfg.pretrained_path = Path(folder)
    plain_env = env_config(train_cfg)
    policy = make_policy(policy_cfg, env_cfg=plain_env)
    pre, post = make_pre_post_processors(policy_cfg, pretrained_path=folder)
    size = max(video_size, plain_env.image_size) if videos else None
    envs = [gym.make(plain_env.gym_id, disable_env_checker=True, **env_config(train_cfg, size).gym_kwargs)
            for _ in range(max(1, min(batch or episodes, episodes)))]
    torch.manual_seed(seed)
    try:
        return evaluate(envs, PolicyActor(policy, pre, post), episodes, seed, eval_dir, videos, desc="ship eval")
    finally:
        for env in envs:
            env.close()

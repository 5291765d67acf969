"""What a shipped policy is made from: the checkpoint's pretrained_model folder (checked before anything is
copied), the facts its card states (agent steps, training time, configuration, the training command) and the env
flags that rebuild its training env."""

from __future__ import annotations

import json
import re
from pathlib import Path

from safetensors import SafetensorError, safe_open

from lerobot_gcvrl.configurations import FLAG_NAMES, recognise
from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig
from lerobot_gcvrl.errors import ShipError
from lerobot_gcvrl.task_table import SUCCESS_THRESHOLDS
from lerobot_gcvrl.validation import _read_json

REPO_ROOT = Path(__file__).resolve().parents[2]
COPIED = ("config.json", "model.safetensors", "train_config.json")
COPIED_GLOBS = ("policy_preprocessor*.json", "policy_preprocessor*.safetensors",
                "policy_postprocessor*.json", "policy_postprocessor*.safetensors")
ENV_FIELDS = ("task", "image_size", "camera", "action_repeat", "episode_length", "success_threshold", "goal_image",
              "hide_target")


def check_source(src: Path) -> dict:
    """The checkpoint's pretrained_model folder must hold a finite gcvrl_tdmpc policy, its processors and the
    train config (the env it was trained in). Returns train_config.json."""
    if not src.is_dir():
        raise ShipError(f"{src} is not a folder: give a checkpoint's pretrained_model folder "
                        "(<run>/checkpoints/<step>/pretrained_model).")
    missing = [f for f in COPIED if not (src / f).is_file()]
    missing += [g for g in ("policy_preprocessor.json", "policy_postprocessor.json") if not (src / g).is_file()]
    if missing:
        raise ShipError(f"{src} is not a lerobot-gcvrl-train pretrained_model folder: {', '.join(missing)} missing.")
    cfg = _read_json(src / "config.json", "the policy config")
    if cfg.get("type") != "gcvrl_tdmpc":
        raise ShipError(f"{src / 'config.json'} is a {cfg.get('type')!r} policy, not gcvrl_tdmpc.")
    train_cfg = _read_json(src / "train_config.json", "the train config")
    if (train_cfg.get("env") or {}).get("type") != "gcvrl_adroit":
        raise ShipError(f"{src / 'train_config.json'} has no gcvrl_adroit env: cannot tell which task to "
                        "evaluate the policy on.")
    check_finite_weights(src)
    return train_cfg


def check_finite_weights(src: Path) -> None:
    for path in sorted(src.glob("*.safetensors")):
        try:
            with safe_open(str(path), framework="pt") as f:
                bad = [k for k in f.keys() if f.get_tensor(k).is_floating_point()
                       and not f.get_tensor(k).isfinite().all()]
        except (SafetensorError, OSError, RuntimeError) as exc:
            raise ShipError(f"{path} is damaged (not a readable safetensors file: {exc}).") from exc
        if bad:
            raise ShipError(f"{path}: {len(bad)} tensors hold NaN/inf (e.g. {bad[:3]}); not shipping it.")


def checkpoint_step(src: Path) -> int | None:
    """Agent steps of the checkpoint: training_state/ beside pretrained_model (online_state.json, else LeRobot's
    training_step.json), else the checkpoint folder's name."""
    state = src.parent / "training_state"
    for name, key in (("online_state.json", "step"), ("training_step.json", "step")):
        if (state / name).is_file():
            try:
                return int(json.loads((state / name).read_text())[key])
            except (OSError, ValueError, KeyError, json.JSONDecodeError):
                pass
    name = src.resolve().parent.name
    return int(name) if name.isdigit() else None


def train_wall_min(src: Path) -> float | None:
    try:
        return round(json.loads((src.parent / "training_state" / "online_state.json").read_text())["wall_s"] / 60, 1)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def config_label(online: dict | None) -> str:
    """The card's configuration line: the Fig. 3 configuration these --online flags make, else the flags."""
    if not online:
        return "offline (lerobot-train, no --online phase)"
    config = recognise(online)
    if config is not None:
        return config.card_label
    return "custom (" + ", ".join(f"{k}={online.get(k)}" for k in FLAG_NAMES) + ")"


def success_rule(task: str, threshold: str) -> str:
    """The task's success test in words, with the thresholds of task_table.py."""
    limits = SUCCESS_THRESHOLDS.get(threshold)
    if limits is None:
        return threshold
    return {"door": f"door hinge >= {limits['door_hinge']} rad", "hammer": f"nail <= {limits['nail']} m from home",
            "pen": "pen orientation within the target's"}.get(task, threshold)


def train_command(src: Path, train_cfg: dict) -> str:
    """The command that trained the checkpoint. A sweep cell's log (<sweep>/logs/<task>_<config>_seed_<n>.log beside
    <sweep>/runs/<task>/<config>/seed_<n>) holds one `$ <command>` line per start: the first trained it, later ones
    resumed it. Otherwise: the equivalent rerun of its train_config.json."""
    out = train_cfg.get("output_dir")
    if out:
        run = Path(out)
        if len(run.parts) >= 5 and run.parts[-4] == "runs" and run.name.startswith("seed_"):
            log = run.parents[3] / "logs" / f"{run.parts[-3]}_{run.parts[-2]}_{run.name}.log"
            try:
                cmds = [line[2:].strip() for line in log.read_text(errors="replace").splitlines()
                        if line.startswith("$ ")]
            except OSError:
                cmds = []
            if cmds:
                tidy = [re.sub(r"^(nice -n -?\d+ )?\S*python\S* -m lerobot_gcvrl\.scripts\.train\b",
                               "lerobot-gcvrl-train", c).replace(f"{REPO_ROOT}/", "") for c in cmds]
                resumes = sum("--resume=true" in c for c in tidy[1:])  # other repeats: restarts that failed
                more = f"\n# then resumed {resumes}x with --resume=true (log: {log})" if resumes else ""
                return tidy[0] + more
    return (f"lerobot-gcvrl-train --config_path={src}/train_config.json --output_dir=<new folder>\n"
            "# (the run's own command was not found; this reruns its exact config)")


def env_config(train_cfg: dict, render_size: int | None = None):
    env = train_cfg["env"]
    return GCVRLAdroitEnvConfig(**{k: env[k] for k in ENV_FIELDS if k in env}, render_size=render_size)


def env_flags(train_cfg: dict) -> list[str]:
    """--env.* flags that rebuild the training env in both eval CLIs (task and image size always, the rest when
    they differ from the defaults)."""
    env = env_config(train_cfg)
    default = GCVRLAdroitEnvConfig(task=env.task)
    flags = [f"--env.task={env.task}", f"--env.image_size={env.image_size}"]
    for k in ENV_FIELDS[2:]:
        if getattr(env, k) != getattr(default, k):
            value = getattr(env, k)
            flags.append(f"--env.{k}={str(value).lower() if isinstance(value, bool) else value}")
    return flags


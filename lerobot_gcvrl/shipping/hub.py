"""Pushing a shipped folder to the hub through LeRobot's own policy push, as `lerobot-train
--policy.push_to_hub=true` does: `policy.push_model_to_hub(train_config)` (config.json, model.safetensors,
train_config.json and the card, here the shipped README.md with LeRobot's card metadata) then
`preprocessor.push_to_hub` / `postprocessor.push_to_hub`. Hub access is checked before anything is shipped
(`check_push`); the local folder is only read."""

from __future__ import annotations

from pathlib import Path

from huggingface_hub import ModelCard, constants
from lerobot.configs.policies import PreTrainedConfig

from lerobot_gcvrl.demos.hub import _check_hub_access
from lerobot_gcvrl.errors import HubPushError, ShipError
from lerobot_gcvrl.shipping.card import CARD, SHIP_INFO


def push(folder: Path, repo_id: str, private: bool = False) -> str:
    """Push a shipped folder with LeRobot's policy push (what lerobot-train does with --policy.push_to_hub=true)."""
    # lazy: lerobot.policies and the train config (LeRobot's datasets) take ~2 s to import, for a push only
    from lerobot.policies import make_pre_post_processors
    from lerobot.policies.factory import get_policy_class

    from lerobot_gcvrl.online.configuration import GCVRLTrainConfig

    folder = Path(folder)
    if not (folder / CARD).is_file() or not (folder / SHIP_INFO).is_file():
        raise ShipError(f"{folder} is not a shipped policy folder (no {CARD} / {SHIP_INFO}): ship it first with "
                        f"lerobot-gcvrl-ship-policy <checkpoint>/pretrained_model --name <name>.")
    card_md = (folder / CARD).read_text()
    cfg = PreTrainedConfig.from_pretrained(folder)
    cfg.pretrained_path = folder
    policy = get_policy_class(cfg.type).from_pretrained(folder)
    policy.config.repo_id, policy.config.private, policy.config.push_to_hub = repo_id, private, True
    train_cfg = GCVRLTrainConfig.from_pretrained(folder)
    train_cfg.policy = policy.config
    pre, post = make_pre_post_processors(cfg, pretrained_path=folder)

    def shipped_card(*_args, **_kwargs) -> ModelCard:  # LeRobot's card step, with our card as its content
        card = ModelCard(card_md)
        card.validate()
        return card

    policy.generate_model_card = shipped_card
    try:
        policy.push_model_to_hub(train_cfg)
        pre.push_to_hub(repo_id)
        post.push_to_hub(repo_id)
    except Exception as exc:
        raise ShipError(f"Pushing {folder} to {repo_id} failed part-way ({type(exc).__name__}: {exc}). The local "
                        "folder is unchanged; rerun the same command to retry (it overwrites the same files).") from exc
    return f"{constants.ENDPOINT}/{repo_id}"


def check_push(repo_id: str | None) -> None:
    """A well-formed repo id and a reachable hub we may write to (the dataset push's check), before any work."""
    if not repo_id or repo_id.count("/") != 1 or not all(repo_id.split("/")):
        raise ShipError(f"--push-to-hub needs --repo-id <user or org>/<name>, got {repo_id!r}.")
    try:
        _check_hub_access(repo_id)
    except HubPushError as exc:
        raise ShipError(f"{exc} Nothing was shipped or uploaded.") from exc

"""Push a local demo dataset to the Hugging Face hub through LeRobot's own `LeRobotDataset.push_to_hub`.

LeRobot creates the dataset repo, uploads the folder, pushes a dataset card (ours: the description of
meta/gcvrl_demos.json) and tags the revision v3.0. The local dataset is only read. Offline, unauthenticated or
unreachable hubs fail early with one `HubPushError` that says what to do.
"""

from __future__ import annotations

import json
from pathlib import Path

from huggingface_hub import HfApi, constants
from huggingface_hub.errors import HfHubHTTPError, LocalTokenNotFoundError, OfflineModeIsEnabled

from lerobot_gcvrl.demos.card import TAGS, dataset_description
from lerobot_gcvrl.demos.features import META_FILE
from lerobot_gcvrl.errors import HubPushError


def _check_hub_access(repo_id: str) -> str:
    """Who we are on the hub; raises HubPushError when offline, logged out, or the hub cannot be reached."""
    if constants.HF_HUB_OFFLINE:
        raise HubPushError(f"Cannot push {repo_id}: HF_HUB_OFFLINE is set. Unset it and retry when online.")
    try:
        who = HfApi().whoami()
    except (LocalTokenNotFoundError, OfflineModeIsEnabled) as exc:
        raise HubPushError(f"Cannot push {repo_id}: not logged in to {constants.ENDPOINT} ({exc}). Run `hf auth "
                           "login` or set HF_TOKEN to a token with write access.") from exc
    except HfHubHTTPError as exc:
        status = getattr(exc.response, "status_code", None)
        if status in (401, 403):
            raise HubPushError(f"Cannot push {repo_id}: the hub at {constants.ENDPOINT} rejected the token "
                               f"(HTTP {status}). Run `hf auth login` or set HF_TOKEN to a write token.") from exc
        raise HubPushError(f"Cannot push {repo_id}: the hub at {constants.ENDPOINT} answered HTTP {status}: "
                           f"{exc}") from exc
    except Exception as exc:  # connection refused, DNS, timeouts: the client raises httpx/requests/OS errors
        raise HubPushError(f"Cannot push {repo_id}: the hub at {constants.ENDPOINT} cannot be reached "
                           f"({type(exc).__name__}: {exc}). Check the network or HF_ENDPOINT.") from exc
    return who.get("name", "?") if isinstance(who, dict) else str(who)


def push_dataset(root: str | Path, repo_id: str, private: bool = False, branch: str | None = None,
                 push_videos: bool = True) -> str:
    """Push the LeRobotDataset at `root` as `repo_id`; returns the dataset's hub URL."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lazy: lerobot.datasets takes ~0.7 s to import

    root = Path(root)
    if not (root / "meta" / "info.json").is_file():
        raise HubPushError(f"{root} is not a LeRobotDataset (no meta/info.json).")
    if repo_id.count("/") != 1 or not all(repo_id.split("/")):
        raise HubPushError(f"--repo-id must look like <user or org>/<name>, got {repo_id!r}.")
    _check_hub_access(repo_id)
    ds = LeRobotDataset(repo_id, root=root, download_videos=False, video_backend="pyav")  # nothing is decoded
    card_kwargs = {}
    meta_file = root / META_FILE
    if meta_file.is_file():
        card_kwargs["dataset_description"] = dataset_description({**json.loads(meta_file.read_text()),
                                                                  "repo_id": repo_id})
    try:
        ds.push_to_hub(branch=branch, tags=TAGS[1:], license="apache-2.0", private=private,
                       push_videos=push_videos, **card_kwargs)
    except Exception as exc:
        raise HubPushError(f"Pushing {root} to {repo_id} failed part-way ({type(exc).__name__}: {exc}). The local "
                           "dataset is unchanged; rerun to retry (unchanged files are skipped).") from exc
    return f"{constants.ENDPOINT}/datasets/{repo_id}"

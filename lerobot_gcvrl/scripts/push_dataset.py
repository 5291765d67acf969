"""Push a demo dataset folder to the Hugging Face hub (LeRobot's push_to_hub: card, v3.0 tag).

    lerobot-gcvrl-push-dataset datasets/gcvrl_adroit_door --repo-id <user>/gcvrl_adroit_door [--private] [--branch B]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lerobot_gcvrl.demos.hub import push_dataset
from lerobot_gcvrl.errors import HubPushError


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", type=Path, help="local LeRobotDataset folder")
    p.add_argument("--repo-id", required=True, help="<user or org>/<name> on the hub")
    p.add_argument("--private", action="store_true", help="create the repo as private")
    p.add_argument("--branch", default=None, help="push to this branch (created if missing)")
    p.add_argument("--no-videos", action="store_true", help="skip videos/")
    a = p.parse_args(argv)
    try:
        url = push_dataset(a.root, a.repo_id, private=a.private, branch=a.branch, push_videos=not a.no_videos)
    except HubPushError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"Pushed {a.root} to {url}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Shipping a trained checkpoint as `policies/<name>/` with a card, and pushing it to the hub
(`lerobot-gcvrl-ship-policy`, scripts/ship_policy.py).

    source.py    the checkpoint checked, the facts its card states, the env flags of both eval CLIs
    evaluate.py  the held-out eval of the shipped copy (lerobot-gcvrl-eval's loading and rollout)
    strip.py     success_strip.jpg: frames of a successful held-out episode and its goal image
    card.py      README.md (the card) and ship_info.json
    folder.py    ship(): copy, evaluate, write, rename into place (nothing half-written is left behind)
    hub.py       push() through LeRobot's policy push, check_push() before anything is done
"""

from lerobot_gcvrl.errors import ShipError
from lerobot_gcvrl.shipping.evaluate import HELD_OUT_SEED
from lerobot_gcvrl.shipping.folder import ship
from lerobot_gcvrl.shipping.hub import check_push, push

__all__ = ["HELD_OUT_SEED", "ShipError", "check_push", "push", "ship"]

"""Discovery shim: LeRobot 0.6.1 auto-imports installed distributions named `lerobot_policy_*`.

Importing this module imports `lerobot_gcvrl`, which registers our env and policy types with LeRobot.
"""

import lerobot_gcvrl  # noqa: F401

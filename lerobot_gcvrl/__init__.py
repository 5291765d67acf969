"""lerobot_gcvrl: goal-conditioned visual RL for dexterous hands with limited demonstrations, as a LeRobot extension.

Importing the package (LeRobot does it for you through the `lerobot_policy_gcvrl` shim) registers:
- the gymnasium envs `lerobot_gcvrl/Adroit{Door,Hammer,Pen}GoalImage-v0` and LeRobot env type `gcvrl_adroit`;
- the LeRobot policy type `gcvrl_tdmpc`;
- our input checks inside `lerobot-train` / `lerobot-eval`, run after LeRobot validates its pipeline config
  (lerobot_gcvrl/lerobot_hooks.py);
- a sys.excepthook that prints our own errors (bad inputs found by those checks) as one line instead of a
  traceback; every other exception is left as it was (lerobot_gcvrl/cli.py).
"""

from lerobot_gcvrl.cli import install_excepthook
from lerobot_gcvrl.envs.rendering import configure_mujoco_gl

# Must run before anything imports mujoco: MuJoCo fixes its GL backend at import time.
configure_mujoco_gl()

from lerobot_gcvrl.envs import configs as _env_configs  # noqa: E402,F401  (registers gcvrl_adroit)
from lerobot_gcvrl.lerobot_hooks import install as install_lerobot_hooks  # noqa: E402
from lerobot_gcvrl.policies.gcvrl_tdmpc import configuration_gcvrl_tdmpc as _policy_config  # noqa: E402,F401

install_lerobot_hooks()
install_excepthook()

__version__ = "0.1.0"

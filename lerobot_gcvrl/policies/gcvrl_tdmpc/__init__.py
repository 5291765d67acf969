"""`gcvrl_tdmpc`: TD-MPC with BC pretraining (MoDem) as a LeRobot policy. Importing the config registers the type."""

from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig

__all__ = ["GCVRLTDMPCConfig"]

"""Demonstration experts: sampling-based MPC on the true simulator (privileged state; never used by the learner)."""

from lerobot_gcvrl.experts.mppi import MPPIConfig, MPPIExpert

__all__ = ["MPPIConfig", "MPPIExpert"]

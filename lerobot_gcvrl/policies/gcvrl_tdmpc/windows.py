"""The training window, defined once: which frames, actions and rewards around a start frame t = 0 a batch holds.

"tdmpc": frames -(frame_stack-1) .. H (the frame stacks of o_0 .. o_H), actions a_0 .. a_{H-1}, rewards
r_0 .. r_{H-1}. "bc": frames -(frame_stack-1) .. 0 (the stack of o_0) and no action/reward window (the frame's own
a_0 and r_0). The policy config's *_delta_indices (what lerobot-train reads), the replay buffer's sampling and the
policy's slicing of a batch all derive from `WindowSpec.for_phase`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class WindowSpec:
    """Frame offsets of a training window. action/reward None: the start frame's own, not a window (LeRobot's
    delta indices None)."""

    observation: tuple[int, ...]
    action: tuple[int, ...] | None
    reward: tuple[int, ...] | None

    @classmethod
    def for_phase(cls, frame_stack: int, horizon: int, phase: str) -> "WindowSpec":
        if phase == "bc":  # lerobot-train then decodes frame_stack frames per video instead of frame_stack + H
            return cls(tuple(range(1 - frame_stack, 1)), None, None)
        steps = tuple(range(horizon))
        return cls(tuple(range(1 - frame_stack, horizon + 1)), steps, steps)

    @classmethod
    def from_policy_config(cls, config) -> "WindowSpec":
        """The window of any LeRobot policy config, from its delta indices (None: only frame 0)."""
        def idx(v):
            return None if v is None else tuple(v)

        return cls(idx(config.observation_delta_indices) or (0,), idx(config.action_delta_indices),
                   idx(config.reward_delta_indices))

    def index(self, t: int) -> int:
        """Position of frame offset t in the observation window: the last frame of o_t's stack."""
        return self.observation.index(t)


"""Balanced sampling between demonstrations and online interaction data (a LeRobot `DataMixer`).

Each batch takes int(share * B) windows from the demo buffer and the rest from the online buffer, where the demo
share follows a schedule of the agent step:
- "none":   0 (online only; configurations a-c),
- "fixed":  a constant share (0.5, as RLPD),
- "linear": start -> end over `steps` agent steps, then constant (MoDem on Adroit: 0.75 -> 0.25 over 50K).
Inside each buffer windows are drawn uniformly, or by priority (`prioritized`, MoDem's PER on both buffers).
Phase 1 (BC pre-training) samples the demos alone (`DemoSampler`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from lerobot.rl import DataMixer

from lerobot_gcvrl.online.buffer import Prioritized, SequenceBuffer
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec

SCHEDULES = ("none", "fixed", "linear")


@dataclass
class DemoShareSchedule:
    kind: str = "linear"
    start: float = 0.75
    end: float = 0.25
    steps: int = 50_000

    def __post_init__(self):
        if self.kind not in SCHEDULES:
            raise ValueError(f"Unknown demo schedule {self.kind!r}; choose one of {list(SCHEDULES)}.")
        for name in ("start", "end"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"demo share {name} must be in [0, 1], got {v}.")
        if self.steps < 1:
            raise ValueError(f"schedule steps must be >= 1, got {self.steps}.")

    def __call__(self, step: int) -> float:
        if self.kind == "none":
            return 0.0
        if self.kind == "fixed":
            return self.start
        frac = min(max(step, 0) / self.steps, 1.0)
        return self.start + frac * (self.end - self.start)


class BalancedMixer(DataMixer):
    """Draws TD-MPC windows from a demo and an online `SequenceBuffer` with a scheduled demo share."""

    def __init__(self, online: SequenceBuffer, demo: SequenceBuffer | None, schedule: DemoShareSchedule,
                 spec: WindowSpec, seed: int = 0, drop_n_last_frames: int = 0,
                 prioritized: Prioritized | None = None):
        if schedule.kind != "none" and demo is None:
            raise ValueError(f"Demo schedule {schedule.kind!r} needs a demo buffer.")
        self.online, self.demo, self.schedule, self.spec = online, demo, schedule, spec
        self.prioritized = prioritized
        self.rng = np.random.default_rng(seed)
        self.drop_n_last_frames = drop_n_last_frames
        self.step = 0  # agent step driving the schedule; the loop sets it

    def set_step(self, step: int) -> None:
        self.step = int(step)

    def demo_count(self, batch_size: int) -> int:
        """Demo windows in a batch of this size at the current step."""
        if self.demo is None or len(self.demo) == 0:
            return 0
        if len(self.online) == 0:
            return batch_size  # before any interaction (phase 1, seeding updates) only demos exist
        return int(self.schedule(self.step) * batch_size)

    def sample(self, batch_size: int) -> dict[str, torch.Tensor]:
        n_demo = self.demo_count(batch_size)
        parts = []
        if n_demo > 0:
            parts.append(self.demo.sample(n_demo, self.spec, self.rng, self.drop_n_last_frames, self.prioritized))
        if batch_size - n_demo > 0:
            parts.append(self.online.sample(batch_size - n_demo, self.spec, self.rng, self.drop_n_last_frames,
                                            self.prioritized))
        if len(parts) == 1:
            batch = parts[0]
        else:
            batch = {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
        batch["is_demo"] = torch.arange(batch_size) < n_demo
        return batch

    def update_priorities(self, index: np.ndarray, is_demo: np.ndarray, priorities: np.ndarray) -> None:
        """Each window's new priority, back to the buffer it came from (`index`: its start frame there)."""
        index, is_demo, priorities = np.asarray(index), np.asarray(is_demo, bool), np.asarray(priorities)
        if is_demo.any():
            self.demo.update_priorities(index[is_demo], priorities[is_demo])
        if (~is_demo).any():
            self.online.update_priorities(index[~is_demo], priorities[~is_demo])


class DemoSampler(DataMixer):
    """Phase 1's batches: D_demo alone, windows starting at uniformly drawn frames (as a BalancedMixer with an empty
    online buffer draws them: the same windows for the same seed)."""

    def __init__(self, demo: SequenceBuffer, spec: WindowSpec, seed: int = 0):
        self.demo, self.spec = demo, spec
        self.rng = np.random.default_rng(seed)

    def sample(self, batch_size: int) -> dict[str, torch.Tensor]:
        batch = self.demo.sample(batch_size, self.spec, self.rng)
        batch["is_demo"] = torch.ones(batch_size, dtype=torch.bool)
        return batch

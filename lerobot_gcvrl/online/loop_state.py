"""Where Algorithm 1 stands (`LoopState`), as checkpoints store it in online_state.json, and its milestones."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from lerobot_gcvrl.online.configuration import OnlineConfig


@dataclass
class LoopState:
    """Where Algorithm 1 stands; checkpoints store it as online_state.json (these keys, this meaning)."""

    step: int = 0  # agent steps taken
    episodes: int = 0  # episodes collected
    bc_done: bool = False  # phase 1 finished
    seeded: bool = False  # the seed_steps updates at the end of seeding are done
    updates: int = 0  # gradient updates after phase 1
    wall_s: float = 0.0  # wall-clock seconds of the run so far (written at each checkpoint)
    next_eval: int = 0  # agent step of the next eval
    next_save: int = 0  # agent step of the next checkpoint
    mixer_rng: dict | None = None  # the BalancedMixer's numpy bit-generator state
    bc_success: float | None = None  # success rate of the BC-only policy after phase 1
    # Prioritized replay: the demo buffer's priorities (it is rebuilt from the dataset at resume; the online
    # buffer's priorities are saved with it).
    demo_priorities: list | None = None
    # A checkpoint written inside an episode's update block (the seed_steps updates at once last an hour on a CPU at
    # TD-MPC's settings): the updates still owed, and that episode's train_log fields, written once they are done.
    pending_updates: int = 0
    pending_episode: dict | None = None

    @classmethod
    def start(cls, oc: OnlineConfig) -> "LoopState":
        return cls(next_eval=oc.eval_freq, next_save=oc.save_freq)

    @classmethod
    def from_dict(cls, d: dict) -> "LoopState":
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d or f.name not in _OPTIONAL})

    def to_dict(self) -> dict:
        # Optional keys at their defaults are left out: the file keeps the keys it always had (older code resumes
        # from it, and from_dict reads older files).
        return {k: v for k, v in asdict(self).items() if k not in _OPTIONAL or v != _OPTIONAL[k]}


# Keys only in some checkpoints (prioritized-replay runs; a block interrupted by a checkpoint), with their defaults.
_OPTIONAL = {"demo_priorities": None, "pending_updates": 0, "pending_episode": None}


def next_milestone(step: int, next_at: int, every: int) -> int:
    """The next multiple-of-`every` milestone after `step`, from `next_at` on."""
    while next_at <= step:
        next_at += every
    return next_at

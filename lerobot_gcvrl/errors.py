"""Every exception class of lerobot_gcvrl, at the bottom of the import graph: this module imports nothing from
lerobot_gcvrl and nothing heavy, so any module (validation, checkpoints, envs, demos, rewards, CLIs) can import its
errors without an import cycle.

GCVRLInputError (a ValueError) and its subclasses are bad inputs found before any work was done; the others keep
the base class of the fault they are (FloatingPointError, RuntimeError, ValueError). The CLIs print the message of
every one of them alone, without a traceback (lerobot_gcvrl/cli.py: `is_ours`).
"""

from __future__ import annotations

from pathlib import Path


class GCVRLInputError(ValueError):
    """A bad input (dataset, env options, checkpoint, goal image) found before any work was done. The CLIs print its
    message alone, without a traceback."""


class DatasetError(GCVRLInputError):
    """A local dataset is missing, incomplete or damaged."""


class FeatureMismatchError(GCVRLInputError):
    """Dataset, env and policy disagree on a feature (shape) or task."""


class GoalImageError(GCVRLInputError):
    """A goal image (--env.goal_image) that cannot be used: a folder, unreadable, too small or too large."""


class DamagedCheckpointError(GCVRLInputError):
    """A checkpoint file is truncated, unreadable or holds non-finite weights."""

    def __init__(self, path: Path | str, reason: str):
        self.path, self.reason = Path(path), reason
        super().__init__(f"{path}: {reason}")


class EnvConfigError(GCVRLInputError):
    """An invalid --env.* option (a ValueError): the CLIs print its message alone."""


class RunLockedError(GCVRLInputError):
    """Another live run writes to this output dir."""


class UnsafeDemoFileError(GCVRLInputError):
    """A demo file needs more than plain data (numpy arrays, lists, dicts, numbers, strings) to load."""


class ModemAlignmentError(GCVRLInputError):
    """A MoDem file's re-simulation does not reproduce what the file itself records (ModemChecks)."""


class VIPWeightsError(GCVRLInputError):
    """A VIP weights file or folder does not load (damaged, another format, wrong architecture): the CLIs print its
    message alone (a ValueError, as before)."""


class VIPWeightsUnavailableError(RuntimeError):
    """VIP weights could not be obtained (offline, unreachable URL, missing hub files)."""


class VideoSourceError(GCVRLInputError):
    """The asked-for training videos cannot be made (no source given, or a source that does not fit the task)."""


class NonFiniteLossError(FloatingPointError):
    """A loss or gradient became NaN/inf: training stops before the optimizer step, so the weights stay finite."""


class NonFiniteCheckpointError(FloatingPointError):
    """The weights or optimizer state hold NaN/inf: the checkpoint is not written."""


class RenderingBackendError(RuntimeError):
    """No usable headless OpenGL backend."""


class HubPushError(RuntimeError):
    """The dataset could not be pushed; the message says why and what to do."""


class ShipError(RuntimeError):
    """The policy could not be shipped or pushed; the message says why and what to do."""


class GridError(ValueError):
    """A grid that cannot run as given; the message says why and what to change."""

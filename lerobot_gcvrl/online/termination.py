"""Stopping a training run cleanly on SIGTERM (online/loop.py acts on the request at the next episode end, or after
the current update inside an update block)."""

from __future__ import annotations

import signal
import threading


class TerminationRequest:
    """SIGTERM (what SLURM and the sweep send) while the loop runs: remembered, acted on at the next episode end
    or after the current update inside an update block (a checkpoint, then exit 143 with the resume command), so
    no work since the last checkpoint is lost."""

    def __init__(self):
        self.received, self._previous = False, None

    def __enter__(self) -> "TerminationRequest":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._on_signal)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)

    def _on_signal(self, signum, frame) -> None:
        self.received = True
        print("SIGTERM: stopping with a checkpoint at the next episode end (or update)", flush=True)

"""One training run per output dir: `<out>/.run.lock` holds the pid and host of the run writing there.

A second start (fresh or --resume) in the same folder is refused with one message while that process lives; a lock
left by a process that is gone (killed, machine rebooted: same host, pid not running) is stale and taken over with a
warning. A lock from another host cannot be checked from here and is refused; its message says how to clear it.
"""

from __future__ import annotations

import json
import logging
import os
import socket
from pathlib import Path

from lerobot_gcvrl.errors import RunLockedError

LOCK_NAME = ".run.lock"
log = logging.getLogger(__name__)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's
        return True
    return True


class RunLock:
    """Context manager: acquire on enter (creating the folder), release on exit (also on errors)."""

    def __init__(self, out: Path):
        self.path = Path(out) / LOCK_NAME
        self.held = self.created = False

    def __enter__(self) -> "RunLock":
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def acquire(self) -> None:
        self.created = not self.path.parent.exists()  # a start that fails before writing leaves no folder
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = {"pid": os.getpid(), "host": socket.gethostname()}
        for _ in range(2):  # a stale lock is removed once, then taken
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self._refuse_or_clear(me)
                continue
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            self.held = True
            return
        raise RunLockedError(f"{self.path} could not be taken (another start took it first).")

    def _refuse_or_clear(self, me: dict) -> None:
        try:
            owner = json.loads(self.path.read_text())
            pid, host = int(owner["pid"]), str(owner["host"])
        except (OSError, ValueError, KeyError, TypeError):
            pid, host = None, None  # unreadable: a start killed while writing it
        if pid is not None and host != me["host"]:
            raise RunLockedError(f"{self.path.parent} is in use by a run on host {host} (pid {pid}). If that run is "
                                 f"gone, delete {self.path} and start again.")
        if pid is not None and _alive(pid):
            raise RunLockedError(f"{self.path.parent} is in use by another run (pid {pid} on this host): one run per "
                                 "output dir. Wait for it, stop it, or give another --output_dir.")
        log.warning("%s: stale lock of pid %s (not running) taken over", self.path, pid)
        self.path.unlink(missing_ok=True)

    def release(self) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False
            if self.created and not any(self.path.parent.iterdir()):
                self.path.parent.rmdir()

"""The C++ pixel kernel of shifted_stacks (csrc/shifted_stacks.cpp), built on first use with torch's cpp_extension.

Built once per machine and torch version (~40 s with g++ and ninja; cached under $TORCH_EXTENSIONS_DIR, default
~/.cache/torch_extensions) and then loaded in well under a second. Where it cannot be built (no compiler) or is
switched off (LEROBOT_GCVRL_PIXEL_KERNEL=0), shifted_stacks runs its PyTorch path, which gives the same numbers.
"""

from __future__ import annotations

import logging
import os
import time
import warnings
from pathlib import Path

log = logging.getLogger(__name__)
SOURCE = Path(__file__).parent / "csrc" / "shifted_stacks.cpp"
NAME = "lerobot_gcvrl_shifted_stacks"
_STATE: dict = {}  # "module" once loaded; "failed" with the reason if it could not be


def _ninja_on_path() -> None:
    """cpp_extension runs `ninja` from PATH; the pip package puts it beside the venv's python, which is not on PATH
    when the venv's python is run without activating the venv (make, CI)."""
    try:
        import ninja  # lazy: only a build needs it, and a missing one is fine (ninja may be on PATH already)
    except ImportError:
        return
    path = os.environ.get("PATH", "")
    if ninja.BIN_DIR not in path.split(os.pathsep):
        os.environ["PATH"] = os.pathsep.join([ninja.BIN_DIR, path]) if path else ninja.BIN_DIR


def _clear_stale_lock(name: str, max_age_s: float = 600.0) -> None:
    """cpp_extension guards a build with a lock file and waits for it forever: a process killed mid-build (a sweep
    job, Ctrl-C) would hang every later one. A build takes < 1 min, so a lock older than max_age_s is stale."""
    try:
        from torch.utils.cpp_extension import _get_build_directory  # lazy: cpp_extension (setuptools) to build only

        lock = Path(_get_build_directory(name, verbose=False)) / "lock"
        if lock.exists() and time.time() - lock.stat().st_mtime > max_age_s:
            lock.unlink(missing_ok=True)
            log.warning("removed a stale build lock %s", lock)
    except Exception:  # private torch API: best effort only
        pass


def enabled() -> bool:
    return os.environ.get("LEROBOT_GCVRL_PIXEL_KERNEL", "1").lower() not in ("0", "false", "no", "off")


def load():
    """The compiled module, or None (switched off, or the build failed: warned once, then the PyTorch path)."""
    if not enabled() or "failed" in _STATE:
        return None
    if "module" not in _STATE:
        try:
            from torch.utils.cpp_extension import load as load_extension  # lazy: setuptools etc., to build only

            _ninja_on_path()
            _clear_stale_lock(NAME)
            log.info("loading the C++ pixel kernel (built on first use on a machine, ~40 s)")
            _STATE["module"] = load_extension(NAME, sources=[str(SOURCE)], extra_cflags=["-O3"], verbose=False)
        except Exception as e:  # no compiler, no ninja, read-only cache: the PyTorch path is exact, only slower
            _STATE["failed"] = f"{type(e).__name__}: {str(e).strip().splitlines()[-1] if str(e).strip() else ''}"
            warnings.warn(f"C++ pixel kernel unavailable ({_STATE['failed'][:300]}); using the PyTorch path "
                          "(same numbers, ~4x slower frame stacking).", RuntimeWarning, stacklevel=2)
            return None
    return _STATE["module"]

"""One error behaviour for every console script: a bad input or a fault the user can fix ends the command with one
line on stderr, `<prog>: error: <what happened and what to do>`, and exit code 1; GCVRL_DEBUG=1 shows the full
traceback instead. Bugs (any other exception) keep their traceback.

One line is printed for
- our own error types (every exception class of lerobot_gcvrl, in errors.py: GCVRLInputError and its subclasses such as
  DatasetError / FeatureMismatchError / DamagedCheckpointError / RunLockedError, NonFiniteLossError,
  NonFiniteCheckpointError, VIPWeightsUnavailableError, the demo importers' UnsafeDemoFileError /
  ModemAlignmentError, ShipError, ...);
- OSError (a missing file, a folder where a file was expected, a read-only folder, a full disk), naming the path;
- a safetensors write that failed (disk full), a malformed JSON file (naming it), and OfflineModeIsEnabled.

pyproject.toml's [project.scripts] point at the entry functions below (`SCRIPTS`). LeRobot's own `lerobot-train` /
`lerobot-eval` are not ours: importing lerobot_gcvrl (LeRobot does, through the lerobot_policy_gcvrl shim) installs
a sys.excepthook that prints one line for our error types only, raised from our hooks, policy or env inside those
CLIs (`install_excepthook`); everything else goes to the previous hook unchanged.
"""

from __future__ import annotations

import errno
import importlib
import json
import os
import sys
from pathlib import Path

DEBUG_ENV = "GCVRL_DEBUG"

SCRIPTS = {  # console script -> the module:function it runs (the function takes no arguments: it reads sys.argv)
    "lerobot-gcvrl-train": "lerobot_gcvrl.scripts.train:main",
    "lerobot-gcvrl-eval": "lerobot_gcvrl.scripts.eval:main",
    "lerobot-gcvrl-record-demos": "lerobot_gcvrl.scripts.record_demos:main",
    "lerobot-gcvrl-push-dataset": "lerobot_gcvrl.scripts.push_dataset:main",
    "lerobot-gcvrl-import-demos": "lerobot_gcvrl.scripts.import_demos:main",
    "lerobot-gcvrl-train-vip": "lerobot_gcvrl.scripts.train_vip:main",
    "lerobot-gcvrl-eval-vip-reward": "lerobot_gcvrl.scripts.eval_vip_reward:main",
    "lerobot-gcvrl-sweep": "lerobot_gcvrl.scripts.sweep:main",
    "lerobot-gcvrl-reward-benchmark": "lerobot_gcvrl.scripts.reward_benchmark:main",
    "lerobot-gcvrl-ship-policy": "lerobot_gcvrl.scripts.ship_policy:cli",
    "lerobot-gcvrl-fidelity": "lerobot_gcvrl.scripts.fidelity:main",
}


def debug() -> bool:
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no", "off")


def is_ours(exc: BaseException) -> bool:
    """Our exception classes are user-facing by design: each message says what to do."""
    return type(exc).__module__.split(".")[0] == "lerobot_gcvrl"


def unwrap(exc: BaseException) -> BaseException:
    """The error itself, not draccus's wrapper: an error in a config's __post_init__ (ours, a malformed JSON file,
    a missing one) reaches the CLI as draccus's "Couldn't instantiate class ..." with the error as its cause."""
    for _ in range(8):
        inner = exc.__cause__ or exc.__context__
        if type(exc).__module__.split(".")[0] != "draccus" or inner is None:
            break
        exc = inner
    return exc


def ours_in(exc: BaseException) -> BaseException | None:
    exc = unwrap(exc)
    return exc if is_ours(exc) else None


def _show(path) -> str:
    """A path as text, also one that is not valid UTF-8 (its bytes escaped)."""
    return os.fsencode(path).decode("utf-8", "backslashreplace") if path is not None else "?"


def _path_in_traceback(exc: BaseException, names: tuple[str, ...], suffix: str = "") -> str | None:
    """The innermost frame's local variable called one of `names` (or any str / Path / file local ending in `suffix`):
    safetensors and json errors do not say which file they were reading or writing."""
    frames, tb = [], exc.__traceback__
    while tb is not None:
        frames.append(tb.tb_frame)
        tb = tb.tb_next
    for frame in reversed(frames):
        for name, value in frame.f_locals.items():
            value = getattr(value, "name", value) if hasattr(value, "read") or hasattr(value, "write") else value
            if not isinstance(value, (str, Path)):
                continue
            if name in names or (suffix and str(value).endswith(suffix) and Path(value).is_file()):
                return _show(value)
    return None


def _os_error(exc: OSError) -> str:
    path = _show(exc.filename) if exc.filename is not None else None
    where = f" {path}" if path else ""
    if exc.errno == errno.ENOSPC:
        return (f"no space left on the device writing{where}. Free disk space (or use another --output_dir) and run "
                "again; a training run resumes from its last complete checkpoint (--resume=true).")
    if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        return (f"cannot write{where}: {exc.strerror} (a read-only folder?). Give a writable folder (--output_dir, "
                "or --root for lerobot-gcvrl-sweep).")
    if isinstance(exc, IsADirectoryError):
        return f"{path} is a directory, expected a file."
    if isinstance(exc, FileNotFoundError) and path and str(exc).startswith("[Errno"):
        return f"{path} does not exist."
    return str(exc) if not str(exc).startswith("[Errno") or not path else f"{path}: {exc.strerror}."


def one_line(exc: BaseException) -> str | None:
    """The one-line message for an error the user can act on; None for a bug (keeps its traceback)."""
    exc = unwrap(exc)
    name = type(exc).__name__
    if is_ours(exc):
        return str(exc)
    if isinstance(exc, json.JSONDecodeError):
        path = _path_in_traceback(exc, ("config_file", "config_path", "json_path"), ".json")
        return f"{path or 'a JSON file'} is not valid JSON ({exc}). Fix or replace the file."
    if name == "SafetensorError":
        path = _path_in_traceback(exc, ("filename", "model_file", "path"))
        if "No space left" in str(exc) or "StorageFull" in str(exc):
            return _os_error(OSError(errno.ENOSPC, "No space left on device", path))
        return f"{path or 'a safetensors file'}: {exc}"
    if name == "OfflineModeIsEnabled":
        return (f"offline (HF_HUB_OFFLINE=1) and this needs the Hugging Face Hub ({exc}). Pass local files instead: "
                "--dataset.root=<a local LeRobotDataset folder>, --online.vip_path=<local VIP weights>, or a local "
                "--policy.path.")
    if isinstance(exc, OSError):
        return _os_error(exc)
    return None


def run_cli(prog: str, fn):
    """Run fn() (a CLI's main: it reads sys.argv); an error the user can act on ends it with one line on stderr and
    exit code 1 (the full traceback with GCVRL_DEBUG=1). An int result is the exit code, as sys.exit(main())."""
    try:
        result = fn()
    except Exception as exc:
        line = one_line(exc)
        if line is None or debug():
            raise
        print(f"{prog}: error: {line}", file=sys.stderr, flush=True)
        raise SystemExit(1) from None
    if isinstance(result, int) and not isinstance(result, bool):
        raise SystemExit(result)
    return result


def _entry(prog: str):
    def entry() -> None:
        module, function = SCRIPTS[prog].split(":")
        run_cli(prog, lambda: getattr(importlib.import_module(module), function)())

    entry.__name__ = entry.__qualname__ = prog.replace("-", "_")
    entry.__doc__ = f"`{prog}` ({SCRIPTS[prog]}) with the common one-line errors."
    return entry


# pyproject.toml [project.scripts]: "lerobot-gcvrl-train = lerobot_gcvrl.cli:lerobot_gcvrl_train", ...
lerobot_gcvrl_train = _entry("lerobot-gcvrl-train")
lerobot_gcvrl_eval = _entry("lerobot-gcvrl-eval")
lerobot_gcvrl_record_demos = _entry("lerobot-gcvrl-record-demos")
lerobot_gcvrl_push_dataset = _entry("lerobot-gcvrl-push-dataset")
lerobot_gcvrl_import_demos = _entry("lerobot-gcvrl-import-demos")
lerobot_gcvrl_train_vip = _entry("lerobot-gcvrl-train-vip")
lerobot_gcvrl_eval_vip_reward = _entry("lerobot-gcvrl-eval-vip-reward")
lerobot_gcvrl_sweep = _entry("lerobot-gcvrl-sweep")
lerobot_gcvrl_reward_benchmark = _entry("lerobot-gcvrl-reward-benchmark")
lerobot_gcvrl_ship_policy = _entry("lerobot-gcvrl-ship-policy")
lerobot_gcvrl_fidelity = _entry("lerobot-gcvrl-fidelity")


# ------------------------------------------------------------------------------------------------ LeRobot's CLIs
def _excepthook(exc_type, exc, tb, previous=None):
    ours = ours_in(exc) if exc is not None else None
    if ours is not None and not debug():
        prog = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python"
        print(f"{prog}: error: {type(ours).__name__}: {ours}", file=sys.stderr, flush=True)
        return
    (previous or sys.__excepthook__)(exc_type, exc, tb)


def install_excepthook() -> None:
    """For `lerobot-train` / `lerobot-eval` (LeRobot's, not ours): an uncaught exception of our types prints one
    line (with the class name; exit code 1 as before) instead of a traceback. Installed once, over whatever hook is
    there (which keeps every other exception)."""
    current = sys.excepthook
    if getattr(current, "_gcvrl", False):
        return

    def hook(exc_type, exc, tb):
        _excepthook(exc_type, exc, tb, current)

    hook._gcvrl = True
    sys.excepthook = hook

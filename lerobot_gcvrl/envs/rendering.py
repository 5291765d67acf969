"""Headless MuJoCo rendering: choose an OpenGL backend before mujoco is imported.

MuJoCo fixes its GL backend at `import mujoco` from the MUJOCO_GL variable, so the choice has to happen first.
We prefer EGL (Mesa llvmpipe in software, or a GPU driver) and fall back to OSMesa; both were measured at the same
speed on a 2-core CPU.
"""

from __future__ import annotations

import ctypes
import os
import sys

from lerobot_gcvrl.errors import RenderingBackendError

# Libraries each backend dlopens (names as mujoco/PyOpenGL look for them) and the Debian packages that ship them.
_BACKEND_LIBS = {
    "egl": ("libEGL.so.1", "libEGL.so"),
    "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"),
}
DEBIAN_PACKAGES = {
    "egl": "libegl1 libgl1 libgles2 libegl-mesa0 libgl1-mesa-dri",
    "osmesa": "libosmesa6",
}


def _loadable(names: tuple[str, ...]) -> bool:
    for name in names:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


def install_hint() -> str:
    return (
        "Install the Debian packages of a headless backend, e.g. `apt-get install -y "
        f"{DEBIAN_PACKAGES['egl']}` (MUJOCO_GL=egl) or `apt-get install -y {DEBIAN_PACKAGES['osmesa']}` "
        "(MUJOCO_GL=osmesa); `make setup` does this."
    )


def configure_mujoco_gl() -> str | None:
    """Set MUJOCO_GL to a backend whose libraries load, unless the user already chose one.

    Returns the backend in force (None when nothing usable was found; rendering then fails with
    `RenderingBackendError` from `check_backend`). Child processes (vector-env workers) inherit the choice.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen
    if "mujoco" in sys.modules:
        # Too late to choose: mujoco already picked its default (GLFW, which needs a display).
        return None
    for backend in ("egl", "osmesa"):
        if _loadable(_BACKEND_LIBS[backend]):
            os.environ["MUJOCO_GL"] = backend
            # PyOpenGL must agree with mujoco about the platform.
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    return None


def check_backend() -> str:
    """Raise one clear error when no headless backend can be used; return the backend otherwise."""
    backend = os.environ.get("MUJOCO_GL", "")
    if not backend:
        if "mujoco" in sys.modules:
            raise RenderingBackendError(
                "mujoco was imported before a headless GL backend was chosen, so it uses GLFW (needs a display). "
                "Set MUJOCO_GL=egl (or osmesa) in the environment, or import lerobot_gcvrl before mujoco. "
                + install_hint()
            )
        raise RenderingBackendError("No headless OpenGL backend (EGL or OSMesa) could be loaded. " + install_hint())
    if backend in _BACKEND_LIBS and not _loadable(_BACKEND_LIBS[backend]):
        raise RenderingBackendError(f"MUJOCO_GL={backend} but its library cannot be loaded. " + install_hint())
    return backend

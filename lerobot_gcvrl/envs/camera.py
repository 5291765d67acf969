"""Cameras for the Adroit scenes and a fast offscreen renderer.

MoDem renders Adroit through the `view_1` camera of the DAPG XMLs. gymnasium-robotics' door and hammer XMLs lack
it, so `load_model_with_cameras` adds it to the model at load time (the site-packages files stay untouched).
Rendering is made fast by turning off shadows, reflections and offscreen multisampling: the probe measured
~12 fps at default settings against 135-167 fps at 84 px on one core.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_gcvrl.envs.rendering import check_backend, install_hint
from lerobot_gcvrl.task_table import CAMERAS
from lerobot_gcvrl.errors import RenderingBackendError

# MoDem's view_1 (DAPG XMLs): pos and intrinsic-xyz euler angles in radians.
VIEW_1_POS = (-0.8, -0.8, 0.8)
VIEW_1_EULER = (0.785, -0.785, -0.785)

# Free cameras that kept hand and object in view through whole demos (probe): lookat, distance, azimuth, elevation.
FREE_CAMERAS = {
    "door": ((0.0, -0.05, 0.2), 1.3, 70.0, -35.0),
    "hammer": ((0.0, -0.1, 0.15), 0.95, 45.0, -25.0),
    "pen": ((0.05, -0.2, 0.25), 0.6, 90.0, -45.0),
}
MODEL_CAMERAS = ("view_1", "fixed", "vil_camera")
# Hammer only: a camera mounted on the nail board, 0.35 m from the nail, looking along +y 10 deg down at it. In view_1
# the nail's travel changes ~30 pixels at 64 px; here ~300 (the shaft vanishes into the board). Mounted on the board
# body, it follows the board's random height, as a camera bolted to the board would.
NAIL_VIEW = "nail_view"
NAIL_VIEW_OFFSET = (0.0, -0.345, 0.061)  # camera position - nail tip (S_target) at reset, world frame (m)
NAIL_VIEW_XYAXES = (1.0, 0.0, 0.0, 0.0, 0.174, 0.985)  # camera x (right) and y (up) axes, world frame


def view_1_quat() -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.asarray(VIEW_1_EULER, dtype=np.float64), "xyz")
    return quat


def load_model_with_cameras(xml_path: str, max_size: int) -> mujoco.MjModel:
    """Compile an Adroit XML with MoDem's view_1 camera added where it is missing, set up for fast offscreen use."""
    spec = mujoco.MjSpec.from_file(xml_path)
    if "view_1" not in {cam.name for cam in spec.cameras}:
        spec.worldbody.add_camera(name="view_1", pos=list(VIEW_1_POS), quat=list(view_1_quat()))
    if spec.body("nail_board") is not None:
        _add_nail_view(spec)
    model = spec.compile()
    # Multisampling must be off before a GL context exists; the framebuffer must hold the largest image we ask for.
    model.vis.quality.offsamples = 0
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, max_size)
    model.vis.global_.offheight = max(model.vis.global_.offheight, max_size)
    return model


def _add_nail_view(spec: mujoco.MjSpec) -> None:
    """Add NAIL_VIEW to the nail board body: its world pose at reset, expressed in the board's frame."""
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    board = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "nail_board")
    nail = data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "S_target")]
    rot = data.xmat[board].reshape(3, 3)  # board -> world
    pos = rot.T @ (nail + np.asarray(NAIL_VIEW_OFFSET) - data.xpos[board])
    x, y = (rot.T @ np.asarray(v) for v in np.asarray(NAIL_VIEW_XYAXES).reshape(2, 3))  # in the board frame
    x, y = x / np.linalg.norm(x), y / np.linalg.norm(y)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, np.cross(x, y)]).reshape(-1))  # camera looks along its -z
    spec.body("nail_board").add_camera(name=NAIL_VIEW, pos=list(pos), quat=list(quat))


class OffscreenCamera:
    """Renders HxWx3 uint8 frames of one camera; the GL context is made on first use."""

    def __init__(self, model: mujoco.MjModel, task: str, camera: str, height: int, width: int):
        if camera not in CAMERAS:
            raise ValueError(f"Unknown camera {camera!r}; choose one of {list(CAMERAS)}.")
        self.model, self.height, self.width = model, height, width
        self._camera = mujoco.MjvCamera()
        if camera == "free":
            lookat, distance, azimuth, elevation = FREE_CAMERAS[task]
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._camera.lookat[:] = lookat
            self._camera.distance, self._camera.azimuth, self._camera.elevation = distance, azimuth, elevation
        else:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._camera.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if self._camera.fixedcamid < 0:
                raise ValueError(f"The {task} scene has no camera {camera!r}.")
        self._renderer: mujoco.Renderer | None = None

    def _make_renderer(self) -> mujoco.Renderer:
        backend = check_backend()
        try:
            renderer = mujoco.Renderer(self.model, self.height, self.width)
        except Exception as exc:  # the GL libraries load but no context can be made
            raise RenderingBackendError(
                f"MuJoCo could not create an offscreen OpenGL context with MUJOCO_GL={backend}: {exc}. "
                + install_hint()
            ) from exc
        flags = renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        return renderer

    def render(self, data: mujoco.MjData) -> np.ndarray:
        if self._renderer is None:
            self._renderer = self._make_renderer()
        self._renderer.update_scene(data, camera=self._camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

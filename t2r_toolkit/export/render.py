"""Headless MuJoCo rendering of a simulated scene from pinhole cameras (`t2r_toolkit.tasks.camera.Camera`).

    build = with_cameras(build, cameras)              # the task builder, plus the cameras and a light
    renderer = FrameRenderer(model, cameras)          # one offscreen OpenGL context (EGL, else OSMesa)
    images = renderer.render(data)                    # {camera name: (H, W, 3) uint8 RGB}

OpenGL needs no display: EGL (a GPU's driver or Mesa's) first, then OSMesa (software); ``MUJOCO_GL=egl`` or
``MUJOCO_GL=osmesa`` picks one. Once EGL's libraries are loaded, MuJoCo's OpenGL loader cannot use OSMesa in the
same process, so a failed EGL raises `TryOSMesa` and ``t2r export`` starts again with ``MUJOCO_GL=osmesa``. Where
neither works, `RenderError` says why and what to install.
"""

from __future__ import annotations

import ctypes.util
import importlib
import logging
import os
import sys
from collections.abc import Callable, Sequence
from typing import Self

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import quat_from_matrix
from t2r_toolkit.tasks.camera import Camera

log = logging.getLogger(__name__)

BACKENDS = ("egl", "osmesa")
LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}
INSTALL_HINT = ("install an EGL or OSMesa driver (Debian/Ubuntu: apt-get install -y libegl1 libosmesa6), "
                "or export without video (--no-video)")
CAMERA_PREFIX = "t2r_camera/"
"""Names of the cameras added to a scene (never clashing with a task's or a hand's)."""
CV_TO_MJ = np.diag([1.0, -1.0, -1.0])
"""OpenCV camera axes (x right, y down, z forward) to MuJoCo's (x right, y up, looking along -z)."""


class RenderError(T2RError):
    """No headless OpenGL, or a camera the renderer cannot draw."""


def with_cameras(build: Callable, cameras: Sequence[Camera], *, msaa_samples: int = 0) -> Callable:
    """``build(scene)`` that also adds ``cameras`` (with their intrinsics), a key light, and an offscreen buffer
    large enough for the largest camera; ``msaa_samples``: multisampling (0: none, the fastest in software)."""

    def build_with_cameras(scene: mujoco.MjSpec):
        instance = build(scene)
        add_cameras(scene, cameras, msaa_samples=msaa_samples)
        return instance

    return build_with_cameras


def add_cameras(scene: mujoco.MjSpec, cameras: Sequence[Camera], *, msaa_samples: int = 0) -> None:
    """Add ``cameras`` (named `CAMERA_PREFIX` + name), a key light and a large enough offscreen buffer to a scene
    before it is compiled (see `with_cameras`)."""
    for cam in cameras:
        R = cam.T_world_cam[:3, :3] @ CV_TO_MJ
        w, h = cam.width, cam.height
        # MuJoCo's principal point is the offset of the image centre from it, in pixel-corner coordinates
        scene.worldbody.add_camera(name=CAMERA_PREFIX + cam.name, pos=cam.T_world_cam[:3, 3].tolist(),
                                   quat=quat_from_matrix(R).tolist(), resolution=[w, h],
                                   sensor_size=[w * 1e-5, h * 1e-5], focal_pixel=[cam.fx, cam.fy],
                                   principal_pixel=[w / 2 - cam.cx - 0.5, h / 2 - cam.cy - 0.5])
    scene.worldbody.add_light(name=CAMERA_PREFIX + "key", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                              pos=[-0.6, 0.3, 1.5], dir=[0.4, -0.2, -1.0],
                              diffuse=[0.6, 0.6, 0.6], specular=[0.1, 0.1, 0.1], castshadow=False)
    scene.visual.global_.offwidth = max([scene.visual.global_.offwidth] + [c.width for c in cameras])
    scene.visual.global_.offheight = max([scene.visual.global_.offheight] + [c.height for c in cameras])
    scene.visual.quality.offsamples = msaa_samples


class TryOSMesa(RenderError):
    """EGL failed in this process and OSMesa is installed: OSMesa works only in a process that never loaded EGL's
    libraries (MuJoCo's OpenGL loader then looks up EGL), so the caller starts again with ``MUJOCO_GL=osmesa``."""


def gl_backend() -> tuple[str, bool]:
    """The headless OpenGL platform to render with, and whether the user chose it: the one PyOpenGL is already
    loaded for, else ``MUJOCO_GL`` when it names one of `BACKENDS`, else EGL."""
    if "OpenGL" in sys.modules and os.environ.get("PYOPENGL_PLATFORM", "").lower() in BACKENDS:
        return os.environ["PYOPENGL_PLATFORM"].lower(), True
    asked = os.environ.get("MUJOCO_GL", "").strip().lower()
    return (asked, True) if asked in BACKENDS else (BACKENDS[0], False)


def _first_sentence(text: object) -> str:
    text = " ".join(str(text).split()) or type(text).__name__
    return text.split(". ")[0].rstrip(".")


def check_gl() -> str:
    """The headless OpenGL platform that renders here (a context is opened and freed); `RenderError` when none."""
    context, backend = open_gl_context(16, 16)
    context.free()
    return backend


def open_gl_context(width: int, height: int):
    """A current headless OpenGL context and its platform's name (see `gl_backend`); `TryOSMesa` when EGL was
    not asked for, failed, and OSMesa is installed; `RenderError` when nothing renders."""
    backend, chosen = gl_backend()
    why = None
    if ctypes.util.find_library(LIBRARIES[backend]) is None:
        why = f"no lib{LIBRARIES[backend]} library"
    else:
        try:
            if "OpenGL" not in sys.modules:
                os.environ["PYOPENGL_PLATFORM"] = backend
            context = importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
            context.make_current()
            log.debug("rendering with %s", backend)
            return context, backend
        except Exception as exc:  # noqa: BLE001 (a missing device or driver raises anything from ImportError to GLError)
            why = _first_sentence(exc)
    if not chosen and ctypes.util.find_library(LIBRARIES["osmesa"]) is not None:
        raise TryOSMesa(f"no headless OpenGL with EGL ({why}); OSMesa is installed: run with MUJOCO_GL=osmesa")
    others = "" if chosen else f"; osmesa: no lib{LIBRARIES['osmesa']} library"
    raise RenderError(f"no headless OpenGL to render robot frames ({backend}: {why}{others}): {INSTALL_HINT}")


class FrameRenderer:
    """Renders a compiled model from the cameras `with_cameras` added (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, cameras: Sequence[Camera]):
        self.model, self.cameras = model, tuple(cameras)
        ids = {c.name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_PREFIX + c.name) for c in cameras}
        missing = [name for name, i in ids.items() if i < 0]
        if missing:
            raise RenderError(f"the scene has no camera {', '.join(missing)}: build it with with_cameras()")
        width = max(c.width for c in self.cameras)
        height = max(c.height for c in self.cameras)
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise RenderError(f"camera images up to {width} x {height} px exceed the offscreen buffer "
                              f"{model.vis.global_.offwidth} x {model.vis.global_.offheight}: build with with_cameras()")
        self.context, self.backend = open_gl_context(width, height)
        self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._scene = mujoco.MjvScene(model, maxgeom=10000)
        self._option = mujoco.MjvOption()
        self._cams = {}
        for name, cam_id in ids.items():
            cam = mujoco.MjvCamera()
            cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, cam_id
            self._cams[name] = cam
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX):  # each costs more than the whole frame in software GL
            self._scene.flags[flag] = False

    def render(self, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """{camera name: (height, width, 3) uint8 RGB, top row first} of the state in ``data``."""
        self.context.make_current()
        out = {}
        for cam in self.cameras:
            mujoco.mjv_updateScene(self.model, data, self._option, None, self._cams[cam.name],
                                   mujoco.mjtCatBit.mjCAT_ALL, self._scene)
            rect = mujoco.MjrRect(0, 0, cam.width, cam.height)
            mujoco.mjr_render(rect, self._scene, self._mjr)
            rgb = np.empty((cam.height, cam.width, 3), np.uint8)
            mujoco.mjr_readPixels(rgb, None, rect, self._mjr)
            out[cam.name] = np.flipud(rgb).copy()
        return out

    def masks(self, data: mujoco.MjData, geoms: np.ndarray) -> dict[str, np.ndarray]:
        """{camera name: (height, width) bool} where one of ``geoms`` (ids) is the nearest surface: a segmentation
        render (each geom drawn in its own flat colour), so what occludes them is left out."""
        self.context.make_current()
        flags = self._scene.flags
        wanted = np.zeros(self.model.ngeom + 1, bool)
        wanted[np.asarray(geoms, int)] = True
        out = {}
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            for cam in self.cameras:
                mujoco.mjv_updateScene(self.model, data, self._option, None, self._cams[cam.name],
                                       mujoco.mjtCatBit.mjCAT_ALL, self._scene)
                rect = mujoco.MjrRect(0, 0, cam.width, cam.height)
                mujoco.mjr_render(rect, self._scene, self._mjr)
                rgb = np.empty((cam.height, cam.width, 3), np.uint8)
                mujoco.mjr_readPixels(rgb, None, rect, self._mjr)
                c = rgb.astype(np.int64)
                seg = c[..., 0] + 256 * c[..., 1] + 65536 * c[..., 2] - 1  # -1: background
                n = self._scene.ngeom
                objid = np.full(n + 1, self.model.ngeom, np.int64)  # the last slot: nothing wanted
                for i in range(n):
                    g = self._scene.geoms[i]
                    if g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                        objid[i] = g.objid
                seg = np.where((seg >= 0) & (seg < n), seg, n)
                out[cam.name] = np.flipud(wanted[objid[seg]]).copy()
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        return out

    def close(self) -> None:
        if self._mjr is not None:
            self.context.make_current()
            self._mjr.free()
            self._mjr = None
            self.context.free()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

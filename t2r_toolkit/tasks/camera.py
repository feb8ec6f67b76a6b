"""Pinhole cameras of a task scene: where robot frames are rendered from when a recording has no camera of its own.

A `Camera` is a pinhole camera in the OpenCV convention: camera frame x right, y down, z forward (the optical
axis); pixel coordinates from the top-left pixel's centre, u right, v down; intrinsics ``fx fy cx cy`` [px]::

    cam = Camera.look_at("front", eye=(-0.5, 0.0, 0.4), target=(0.0, 0.0, 0.08), width=320, height=240)
    uv, depth = cam.project(points_world)       # (N, 2) [px], (N,) [m] along the optical axis
    small = cam.resized(160)                    # the same view at 160 x 120

`default_camera(object_position)` is the base `Task.cameras`: one camera named ``front`` on the operator's side of the
table (-x, see the world frame in `t2r_toolkit.tasks.base`), looking down at the object from 35 degrees.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from t2r_toolkit.errors import T2RError

DEFAULT_WIDTH, DEFAULT_HEIGHT = 320, 240
DEFAULT_FOVY_DEG = 50.0
"""[deg] vertical field of view of the default camera: the table from the object to the goal regions."""
FRONT_DISTANCE_M = 0.65
"""[m] from the default camera to the point it looks at."""
FRONT_ELEVATION_DEG = 35.0
"""[deg] above the table plane, as a person standing at the table sees it."""
FRONT_TARGET_HEIGHT_M = 0.10
"""[m] the default camera looks this far above the object's start: between the object and the lifted hand."""


class CameraError(T2RError):
    """A camera with an impossible pose or intrinsics."""


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: its world pose (OpenCV axes), image size and intrinsics."""

    name: str
    T_world_cam: np.ndarray
    """(4, 4) the camera frame in the world: x right, y down, z forward (OpenCV)."""
    width: int
    """[px]"""
    height: int
    """[px]"""
    fx: float
    """[px] focal length along u."""
    fy: float
    """[px] focal length along v."""
    cx: float
    """[px] principal point, from the centre of the top-left pixel."""
    cy: float
    """[px]"""

    def __post_init__(self) -> None:
        T = np.asarray(self.T_world_cam, float)
        if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4) \
                or np.linalg.det(T[:3, :3]) < 0:
            raise CameraError(f"camera {self.name!r}: T_world_cam must be a rigid (4, 4) transform")
        if int(self.width) < 1 or int(self.height) < 1:
            raise CameraError(f"camera {self.name!r}: image size {self.width} x {self.height} px must be positive")
        if not (self.fx > 0 and self.fy > 0):
            raise CameraError(f"camera {self.name!r}: focal lengths fx = {self.fx}, fy = {self.fy} px must be > 0")
        object.__setattr__(self, "T_world_cam", T)

    @classmethod
    def look_at(cls, name: str, eye: Sequence[float], target: Sequence[float], *, width: int = DEFAULT_WIDTH,
                height: int = DEFAULT_HEIGHT, fovy_deg: float = DEFAULT_FOVY_DEG) -> Camera:
        """A camera at ``eye`` [m] whose optical axis passes through ``target`` [m], world z up in the image."""
        z = np.asarray(target, float) - np.asarray(eye, float)
        if np.linalg.norm(z) < 1e-9:
            raise CameraError(f"camera {name!r}: eye and target coincide")
        z /= np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        if np.linalg.norm(x) < 1e-9:
            raise CameraError(f"camera {name!r}: looks straight along world z; give a target off the vertical")
        x /= np.linalg.norm(x)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
        T[:3, 3] = eye
        f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2)
        return cls(name, T, int(width), int(height), f, f, (width - 1) / 2, (height - 1) / 2)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) the intrinsic matrix [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        return math.degrees(2 * math.atan(0.5 * self.height / self.fy))

    def resized(self, width: int) -> Camera:
        """The same view at ``width`` px, the height by the same factor (rounded); intrinsics scaled with it."""
        s = width / self.width
        height = max(1, round(self.height * s))
        sy = height / self.height
        return Camera(self.name, self.T_world_cam, int(width), int(height), self.fx * s, self.fy * sy,
                      (self.cx + 0.5) * s - 0.5, (self.cy + 0.5) * sy - 0.5)

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) [px] and depths (N,) [m] of world points (N, 3); depth <= 0: behind."""
        p = np.atleast_2d(np.asarray(points_world, float))
        R, t = self.T_world_cam[:3, :3], self.T_world_cam[:3, 3]
        cam = (p - t) @ R
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.column_stack([self.fx * cam[:, 0] / z + self.cx, self.fy * cam[:, 1] / z + self.cy])
        return uv, z


def default_camera(object_position, *, width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT) -> Camera:
    """The ``front`` camera of a task instance whose object starts at ``object_position`` (3,) [m, world]: from the
    operator's side (-x), looking at it."""
    x, y, z = (float(v) for v in object_position[:3])
    target = np.array([x, y, z + FRONT_TARGET_HEIGHT_M])
    elevation = math.radians(FRONT_ELEVATION_DEG)
    eye = target + FRONT_DISTANCE_M * np.array([-math.cos(elevation), 0.0, math.sin(elevation)])
    return Camera.look_at("front", eye, target, width=width, height=height)

"""Geometry of a hand's links for the scaffolder: points, and collision boxes where the URDF has none usable.

Collision primitives are boxes: URDF has no capsule, and MuJoCo's box contacts are fast and stable
for the IK's distance rows and the simulation. A link's box is fitted (oriented bounding box,
trimesh) to its visual mesh when one can be read, else laid along its bone (from its joint to the
next joint, or to the fingertip) with a square section that scales with the bone's length.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

log = logging.getLogger(__name__)

BONE_WIDTH = 0.35
"""Section of a bone box as a fraction of its length, clipped to `BONE_WIDTH_M`."""
BONE_WIDTH_M = (0.008, 0.016)
PAD_THICKNESS_M = 0.0025
MAX_MESH_POINTS = 4000


@dataclass(frozen=True)
class Box:
    """A box collision in a link's frame: centre [m], rotation (3x3, columns = box axes), full extents [m]."""

    centre: np.ndarray
    R: np.ndarray
    extents: np.ndarray
    source: str

    def rpy(self) -> np.ndarray:
        """URDF roll-pitch-yaw of ``R`` (R = Rz(y) Ry(p) Rx(r))."""
        R = self.R
        pitch = np.arcsin(-np.clip(R[2, 0], -1.0, 1.0))
        if abs(R[2, 0]) < 1 - 1e-9:
            roll, yaw = np.arctan2(R[2, 1], R[2, 2]), np.arctan2(R[1, 0], R[0, 0])
        else:  # gimbal lock: put everything in yaw
            roll, yaw = 0.0, np.arctan2(-R[0, 1], R[1, 1])
        return np.array([roll, pitch, yaw])

    def corners(self) -> np.ndarray:
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.5
        return self.centre + (signs * self.extents) @ self.R.T


def origin_matrix(origin) -> np.ndarray:
    return np.eye(4) if origin is None else np.asarray(origin, float)


def mesh_points(filename: Path, origin, scale) -> np.ndarray | None:
    """Vertices [m] of a mesh file in its link's frame (the visual's origin and scale applied), or None."""
    import trimesh

    try:
        loaded = trimesh.load(str(filename), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for unreadable or unsupported files
        log.info("cannot read mesh %s: %s", filename, exc)
        return None
    vertices = np.asarray(getattr(loaded, "vertices", ()), float)
    if vertices.ndim != 2 or len(vertices) < 4:
        return None
    if len(vertices) > MAX_MESH_POINTS:
        vertices = vertices[np.random.default_rng(0).choice(len(vertices), MAX_MESH_POINTS, replace=False)]
    if scale is not None:
        vertices = vertices * np.asarray(scale, float).reshape(-1)[:3] if np.size(scale) >= 3 else vertices * float(
            np.asarray(scale).reshape(-1)[0])
    T = origin_matrix(origin)
    return vertices @ T[:3, :3].T + T[:3, 3]


def fit_box(points: np.ndarray, source: str) -> Box:
    """The oriented bounding box of ``points`` (N, 3)."""
    import trimesh

    to_origin, extents = trimesh.bounds.oriented_bounds(points)
    T = np.linalg.inv(to_origin)
    return Box(centre=T[:3, 3], R=T[:3, :3], extents=np.maximum(np.asarray(extents, float), 1e-3), source=source)


def bone_box(start: np.ndarray, end: np.ndarray, up: np.ndarray, source: str, width: float | None = None) -> Box:
    """A box from ``start`` to ``end`` (link frame) with a square section, one side facing ``up``."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    z = axis / max(length, 1e-9)
    x = up - z * (up @ z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 1.0, 0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    w = width if width is not None else float(np.clip(BONE_WIDTH * length, *BONE_WIDTH_M))
    return Box(centre=0.5 * (start + end), R=np.column_stack([x, y, z]), extents=np.array([w, w, max(length, w)]),
               source=source)


def geom_points(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> np.ndarray:
    """World points on a compiled collision geom's surface (corners, end caps, mesh vertices)."""
    size, kind = model.geom_size[g], model.geom_type[g]
    R, p = data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g]
    axes = np.vstack([np.eye(3), -np.eye(3)])
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        local = axes * size[0]
    elif kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        ends = np.array([[0, 0, size[1]], [0, 0, -size[1]]])
        local = (ends[:, None, :] + axes[None, :, :] * size[0]).reshape(-1, 3)
    elif kind == mujoco.mjtGeom.mjGEOM_MESH:
        m = model.geom_dataid[g]
        local = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
    else:
        local = np.zeros((1, 3))
    return local @ R.T + p

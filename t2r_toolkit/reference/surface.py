"""Geometry for contact targets: fingertip surface points, an object cut from a scene, nearest surface points."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import body_matrix
from t2r_toolkit.sim.objects import OBJECT_BODY, copy_geoms, is_collision_geom

# -- geometry: fingertip surface points and an object to avoid -----------------------------------------
SUPPORT_TOLERANCE_M = 0.001
"""[m] surface points this close to the furthest one along a direction count as furthest: a flat face (a box's
end, a cylinder's side) has a whole patch of them, and the point taken is its middle, not the corner that a
rounding-level tilt of the direction picks (a mirrored hand picked the other corner: 8 mm on an Inspire tip)."""


def support_point(model: mujoco.MjModel, data: mujoco.MjData, g: int, direction: np.ndarray,
                  tolerance: float = SUPPORT_TOLERANCE_M) -> np.ndarray:
    """World point of geom ``g`` furthest along the unit ``direction`` (primitives and meshes): the middle of the
    points within ``tolerance`` [m] of the furthest."""
    R = data.geom_xmat[g].reshape(3, 3)
    u = R.T @ direction
    s = model.geom_size[g]
    kind = model.geom_type[g]
    G = mujoco.mjtGeom

    def side(value: float, half: float) -> float:  # a flat extent (its two ends within tolerance): its middle
        return 0.0 if 2.0 * half * abs(value) <= tolerance else float(np.sign(value))

    if kind == G.mjGEOM_SPHERE:
        local = s[0] * u
    elif kind == G.mjGEOM_CAPSULE:
        local = np.array([0, 0, side(u[2], s[1]) * s[1]]) + s[0] * u
    elif kind == G.mjGEOM_CYLINDER:
        radial = np.array([u[0], u[1], 0.0])
        norm = np.linalg.norm(radial)
        flat = s[0] * (1.0 - norm) <= tolerance  # along the axis: the whole end disc is within tolerance
        local = np.array([0, 0, side(u[2], s[1]) * s[1]]) + (0 if flat else s[0] * radial / norm)
    elif kind == G.mjGEOM_ELLIPSOID:
        local = s**2 * u / np.linalg.norm(s * u)
    elif kind == G.mjGEOM_BOX:
        local = np.array([side(u[i], s[i]) * s[i] for i in range(3)])
    elif kind == G.mjGEOM_MESH:
        mesh = model.geom_dataid[g]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        verts = model.mesh_vert[start:start + count]
        proj = verts @ u
        local = verts[proj >= proj.max() - tolerance].mean(axis=0)
    else:
        local = np.zeros(3)
    return data.geom_xpos[g] + R @ local


def tip_surface_points(model: mujoco.MjModel, data: mujoco.MjData, frames: list[tuple[str, int]]) -> list[np.ndarray | None]:
    """For each (kind, id) frame: the point (world, at the current kinematics) of its link's collision geoms furthest
    along the finger, i.e. from the link's joint through the frame origin (the middle of those within
    `SUPPORT_TOLERANCE_M` of the furthest); None when the link has no geoms."""
    out = []
    for kind, i in frames:
        body = model.site_bodyid[i] if kind == "site" else i
        origin = data.site_xpos[i] if kind == "site" else data.xpos[i]
        weld = model.body_weldid[body]
        geoms = [g for g in range(model.ngeom) if model.body_weldid[model.geom_bodyid[g]] == weld
                 and is_collision_geom(model, g)]
        if not geoms:
            out.append(None)
            continue
        anchor = data.xpos[weld]
        direction = origin - anchor
        if np.linalg.norm(direction) < 1e-6:
            direction = np.mean(data.geom_xpos[geoms], axis=0) - anchor
        direction /= max(np.linalg.norm(direction), 1e-12)
        points = np.array([support_point(model, data, g, direction) for g in geoms])
        proj = points @ direction
        out.append(points[proj >= proj.max() - SUPPORT_TOLERANCE_M].mean(axis=0))
    return out


def add_object(mj: mujoco.MjSpec, obstacle: mujoco.MjSpec | str | Path, name: str = OBJECT_BODY) -> mujoco.MjsBody:
    """Copy the rigid geoms of ``obstacle`` (an MjSpec or MJCF path; its first body is the object frame) into a
    mocap body ``name`` of ``mj``."""
    src = mujoco.MjSpec.from_file(str(obstacle)) if isinstance(obstacle, (str, Path)) else obstacle
    try:
        model = src.compile()
    except ValueError as exc:
        raise T2RError(f"the object model does not compile: {exc}") from None
    if model.nbody < 2:
        raise T2RError("the object model has no body: put its geoms in a body (the object frame)")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    body = mj.worldbody.add_body(name=name, mocap=True)
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0 and is_collision_geom(model, g)]
    copy_geoms(mj, body, model, data, geoms, body_matrix(data, 1))
    return body


class ObjectSurface:
    """Nearest points on an object's collision surface (primitives and convex meshes, by `mujoco.mj_geomDistance`
    from a point probe), in the object frame.

        surface = ObjectSurface(obstacle)
        point, distance, normal = surface.nearest(p_obj, max_distance=0.05)   # distance < 0 inside
    """

    PROBE_RADIUS = 1e-4

    def __init__(self, obstacle: mujoco.MjSpec | str | Path):
        mj = mujoco.MjSpec()
        add_object(mj, obstacle)
        probe = mj.worldbody.add_body(name="t2r_probe", mocap=True)
        probe.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[self.PROBE_RADIUS, 0, 0], contype=0, conaffinity=0)
        self.model = mj.compile()
        self.data = mujoco.MjData(self.model)
        self._probe_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "t2r_probe")
        self._probe_mocap = int(self.model.body_mocapid[self._probe_body])
        self._probe = int(np.nonzero(self.model.geom_bodyid == self._probe_body)[0][0])
        self.geoms = [g for g in range(self.model.ngeom) if g != self._probe]
        if not self.geoms:
            raise T2RError("the object model has no collision geoms")
        self._fromto = np.zeros(6)

    def nearest(self, point: np.ndarray, max_distance: float) -> tuple[np.ndarray, float, np.ndarray] | None:
        """(surface point, signed distance [m], outward normal) for ``point`` (3,) in the object frame; None when
        every geom is farther than ``max_distance``."""
        m, d = self.model, self.data
        d.mocap_pos[self._probe_mocap] = point
        mujoco.mj_kinematics(m, d)
        best = None
        for g in self.geoms:
            dist = mujoco.mj_geomDistance(m, d, self._probe, g, max_distance, self._fromto) + self.PROBE_RADIUS
            if dist < max_distance and (best is None or dist < best[1]):
                best = (self._fromto[3:].copy(), dist, g)
        if best is None:
            return None
        surface, dist, g = best
        point = np.asarray(point, float)
        away = point - surface
        if np.linalg.norm(away) < 1e-9:  # on the surface: away from the geom's centre
            away = point - d.geom_xpos[g]
        normal = away / max(float(np.linalg.norm(away)), 1e-12)
        return surface, dist, (normal if dist >= 0 else -normal)

    def ray(self, origin: np.ndarray, direction: np.ndarray) -> float | None:
        """Distance [m] from ``origin`` (3,) along the unit ``direction`` (3,) to the first surface it meets (object
        frame), or None when it meets none."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        geom = np.zeros(1, np.int32)
        dist = mujoco.mj_ray(m, d, np.asarray(origin, float), np.asarray(direction, float), None, 1,
                             self._probe_body, geom)
        return None if dist < 0 else float(dist)

"""A simulated scene's geoms as Foxglove ``SceneEntity`` primitives: the robot hand coloured by its contacts.

    geoms = SceneGeoms(model, spec, robot_prefix="robot/", object_body=scene.object_body)
    update = geoms.update(data, forces, threshold, timestamp)   # foxglove.messages.SceneUpdate: robot, object
    static = geoms.static(data, timestamp)                      # the table and the rest, once

Every geom becomes the primitive of its shape, posed in the ``world`` frame from ``data.geom_xpos``/``geom_xmat``:
a box a cube, a sphere or ellipsoid a sphere, a cylinder a cylinder, a capsule a cylinder and two spheres, a mesh
a triangle list; planes and invisible geoms (alpha 0) are left out. The robot hand's geoms of a tactile region are
`CONTACT` while the region's net force is at or above the threshold (the export's ``observation.tactile``), else
`PAD`; its other geoms `ROBOT`. The object keeps its model colour.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from t2r_toolkit.demo.foxglove import require_messages
from t2r_toolkit.hands.spec import HandSpec

ROBOT = (0.62, 0.64, 0.70, 1.0)
PAD = (0.30, 0.60, 1.00, 1.0)
CONTACT = (1.00, 0.15, 0.10, 1.0)
"""RGBA of the robot's geoms: links, tactile pads without contact, pads in contact."""


class SceneGeoms:
    """The geoms of a compiled scene split into the robot hand, the object and the rest (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, spec: HandSpec, *, robot_prefix: str, object_body: int):
        self.model = model
        self.m = require_messages()
        visible = [g for g in range(model.ngeom) if model.geom_rgba[g, 3] > 0
                   and model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
        robot_bodies = {b for b in range(model.nbody) if model.body(b).name.startswith(robot_prefix)}
        object_bodies = {b for b in range(model.nbody) if _descends(model, b, object_body)}
        self.robot = [g for g in visible if model.geom_bodyid[g] in robot_bodies]
        self.object = [g for g in visible if model.geom_bodyid[g] in object_bodies]
        self.rest = [g for g in visible if g not in set(self.robot) | set(self.object)]
        self.region_of: dict[int, int] = {}
        """Robot geom id -> its tactile region's index (the hand file's region order)."""
        for k, (region, cfg) in enumerate(spec.tactile_regions.items()):
            for name in cfg.geoms:
                g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, robot_prefix + name)
                if g >= 0:
                    self.region_of[g] = k

    def update(self, data: mujoco.MjData, forces: np.ndarray, threshold: float, timestamp) -> object:
        """The robot (coloured by ``forces`` (K,) [N] against ``threshold`` [N]) and the object, now."""
        colours = [CONTACT if g in self.region_of and forces[self.region_of[g]] >= threshold
                   else PAD if g in self.region_of else ROBOT for g in self.robot]
        return self.m.SceneUpdate(entities=[
            self.entity("robot", data, self.robot, colours, timestamp),
            self.entity("object", data, self.object, [tuple(self.model.geom_rgba[g]) for g in self.object],
                        timestamp)])

    def static(self, data: mujoco.MjData, timestamp) -> object:
        """Everything else (table, goal regions, fixtures) as posed in ``data``: written once."""
        return self.m.SceneUpdate(entities=[self.entity("scene", data, self.rest,
                                                        [tuple(self.model.geom_rgba[g]) for g in self.rest],
                                                        timestamp)])

    def entity(self, name: str, data: mujoco.MjData, geoms: Sequence[int], colours: Sequence[tuple], timestamp):
        m, model = self.m, self.model
        parts: dict[str, list] = {"cubes": [], "spheres": [], "cylinders": [], "triangles": []}
        quat = np.zeros(4)
        for g, rgba in zip(geoms, colours):
            mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
            R = data.geom_xmat[g].reshape(3, 3)
            pos = data.geom_xpos[g]
            size = model.geom_size[g]
            colour = m.Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))
            kind = mujoco.mjtGeom(int(model.geom_type[g]))
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                parts["cubes"].append(m.CubePrimitive(pose=_pose(m, pos, quat), size=_vec(m, 2 * size), color=colour))
            elif kind in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
                d = 2 * (size if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID else np.full(3, size[0]))
                parts["spheres"].append(m.SpherePrimitive(pose=_pose(m, pos, quat), size=_vec(m, d), color=colour))
            elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
                r, h = size[0], size[1]
                parts["cylinders"].append(m.CylinderPrimitive(pose=_pose(m, pos, quat), size=_vec(m, [2 * r, 2 * r, 2 * h]),
                                                              bottom_scale=1.0, top_scale=1.0, color=colour))
                if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    for end in (-h, h):
                        parts["spheres"].append(m.SpherePrimitive(pose=_pose(m, pos + end * R[:, 2], quat),
                                                                  size=_vec(m, [2 * r] * 3), color=colour))
            elif kind == mujoco.mjtGeom.mjGEOM_MESH:
                mesh = model.geom_dataid[g]
                verts = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
                faces = model.mesh_face[model.mesh_faceadr[mesh]:model.mesh_faceadr[mesh] + model.mesh_facenum[mesh]]
                parts["triangles"].append(m.TriangleListPrimitive(
                    pose=_pose(m, pos, quat), points=[m.Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in verts],
                    indices=[int(i) for i in faces.ravel()], color=colour))
        return m.SceneEntity(timestamp=timestamp, frame_id="world", id=name, **parts)


def _descends(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return body == ancestor


def _vec(m, v) -> object:
    return m.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _pose(m, pos, quat_wxyz) -> object:
    return m.Pose(position=_vec(m, pos), orientation=m.Quaternion(x=float(quat_wxyz[1]), y=float(quat_wxyz[2]),
                                                                  z=float(quat_wxyz[3]), w=float(quat_wxyz[0])))

"""The task's object in a scene: rebuilding a demonstration's task scene, and the object cut out of it alone.

    build = scene_builder(DemoMetadata.of(demo))        # build(scene) -> TaskInstance (table, object)
    geometry = task_object_geometry(build)              # ObjectGeometry: what an object-aware retargeter gets
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from t2r_toolkit.demo.metadata import DemoMetadata
from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import body_matrix, invert

OBJECT_BODY = "t2r_object"
"""The body that holds an object cut from a scene (its frame is the object frame)."""
FIXTURE_BODY = "t2r_fixtures"
"""The body that holds a scene's static fixtures (table, board, cabinet); its frame is the world frame."""


def is_collision_geom(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


def scene_builder(meta: DemoMetadata) -> Callable:
    from t2r_toolkit.tasks.base import get_task

    """``build(scene)``: adds the demonstration's task (table, object) to ``scene`` as it was recorded."""
    meta.require("task", "seed")
    task = get_task(meta.task)
    obj, seed, randomize = meta.object, meta.seed, meta.randomize
    return lambda scene: task.build(scene, object=obj, seed=seed, randomize=randomize)


def scene_object(build: Callable):
    """The object of the task scene that ``build(scene)`` adds (see `scene_builder`), alone, as a `mujoco.MjSpec`."""
    return _scene_parts(build)[0]


def _scene_parts(build: Callable) -> tuple[mujoco.MjSpec, mujoco.MjSpec | None]:
    """The object of ``build``'s scene alone (object frame), and its static fixtures in one body at the world frame
    (None when the task names none)."""
    scene = mujoco.MjSpec()
    instance = build(scene)
    model = scene.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    obj = object_spec(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, instance.object_body))
    geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in instance.fixture_geoms]
    unknown = [name for name, g in zip(instance.fixture_geoms, geoms) if g < 0]
    if unknown:  # a silently dropped fixture would turn off the hand's clearance from it
        raise T2RError(f"task scene: fixture geom(s) {', '.join(map(repr, unknown))} are not in the scene")
    geoms = [g for g in geoms if is_collision_geom(model, g)]
    if not geoms:
        return obj, None
    fixtures = mujoco.MjSpec()
    copy_geoms(fixtures, fixtures.worldbody.add_body(name=FIXTURE_BODY), model, data, geoms, np.eye(4))
    return obj, fixtures


@dataclass(frozen=True)
class ObjectGeometry:
    """The manipulated object alone: its collision geoms in one body whose frame is the object frame (what
    `Observation.object_pose` places), and the scene's static fixtures (the table, a board, a cabinet: what the hand
    must keep clear of) in one body at the world frame, as MJCF text so that they cross process boundaries."""

    name: str
    xml: str
    fixtures_xml: str | None = None

    @classmethod
    def from_spec(cls, name: str, spec: mujoco.MjSpec, fixtures: mujoco.MjSpec | None = None) -> ObjectGeometry:
        return cls(name, spec.to_xml(), None if fixtures is None else fixtures.to_xml())

    def mjspec(self) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_string(self.xml)

    def fixtures(self) -> mujoco.MjSpec | None:
        """The scene's static fixtures (world frame), or None."""
        return None if self.fixtures_xml is None else mujoco.MjSpec.from_string(self.fixtures_xml)

    def surface_points(self, count: int, *, seed: int = 0) -> np.ndarray:
        """(count, 3) [m] points sampled uniformly on the object's surface, in the object frame."""
        import trimesh

        model = self.mjspec().compile()
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        meshes = [m for m in (_geom_mesh(model, data, g) for g in range(model.ngeom)) if m is not None]
        if not meshes:
            raise T2RError(f"object {self.name!r} has no geometry to sample points on")
        mesh = trimesh.util.concatenate(meshes)
        points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
        return np.asarray(points, float)


def _geom_mesh(model, data, g: int):
    """A trimesh of compiled geom ``g`` in the world frame of ``data`` (None for planes and unknown types)."""
    import trimesh

    kind, size = model.geom_type[g], model.geom_size[g]
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif kind == G.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=size[0])
    elif kind == G.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0])
    elif kind == G.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1])
    elif kind == G.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        mesh.apply_scale(size)
    elif kind == G.mjGEOM_MESH:
        m = model.geom_dataid[g]
        verts = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
        faces = model.mesh_face[model.mesh_faceadr[m]:model.mesh_faceadr[m] + model.mesh_facenum[m]]
        mesh = trimesh.Trimesh(verts.copy(), faces.copy(), process=False)
    else:
        return None
    T = np.eye(4)
    T[:3, :3] = data.geom_xmat[g].reshape(3, 3)
    T[:3, 3] = data.geom_xpos[g]
    mesh.apply_transform(T)
    return mesh


def task_object_geometry(build: Callable, name: str = "object"):
    """The object (and the fixtures) of ``build``'s scene as the `ObjectGeometry` a retargeter that needs it is built
    with."""
    return ObjectGeometry.from_spec(name, *_scene_parts(build))


def object_spec(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> mujoco.MjSpec:
    """A model of ``body`` alone (its collision geoms in one body, the object frame) at the kinematics of ``data``:
    the ``obstacle`` of a retargeter, cut from a whole scene."""
    out = mujoco.MjSpec()
    geoms = [g for g in np.nonzero(model.geom_bodyid == body)[0] if is_collision_geom(model, g)]
    copy_geoms(out, out.worldbody.add_body(name=OBJECT_BODY), model, data, geoms, body_matrix(data, body))
    return out


def copy_geoms(mj: mujoco.MjSpec, body: mujoco.MjsBody, model: mujoco.MjModel, data: mujoco.MjData, geoms,
               T_world_frame: np.ndarray) -> None:
    """Add the compiled ``geoms`` (meshes included) to ``body`` of ``mj``, placed relative to ``T_world_frame`` (the
    new body's frame, at the kinematics of ``data``)."""
    T = invert(T_world_frame)
    for g in geoms:
        R = T[:3, :3] @ data.geom_xmat[g].reshape(3, 3)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, R.reshape(9))
        kw = {}
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            m = model.geom_dataid[g]
            verts = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
            faces = model.mesh_face[model.mesh_faceadr[m]:model.mesh_faceadr[m] + model.mesh_facenum[m]]
            name = f"{body.name}_mesh{g}"
            mj.add_mesh(name=name, uservert=verts.reshape(-1).tolist(), userface=faces.reshape(-1).tolist())
            kw["meshname"] = name
        body.add_geom(type=model.geom_type[g], size=model.geom_size[g].tolist(),
                      pos=(T[:3, :3] @ data.geom_xpos[g] + T[:3, 3]).tolist(), quat=quat.tolist(), **kw)

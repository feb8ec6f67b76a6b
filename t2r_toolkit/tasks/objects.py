"""Task objects: named shapes built from trimesh primitives and meshes, turned into MuJoCo geoms.

An object is a tuple of `Piece`s in the **object frame** (z is the object's up axis; the origin is the centre of
its bounding box, except the mug, whose origin is the centre of its cylindrical body with the handle towards +x).
Each piece is a MuJoCo primitive (box, cylinder, sphere, capsule) or a mesh; a mesh piece is drawn as the mesh
and collides as its convex hull (MuJoCo's rule), so a mug's cavity is drawn but not simulated.
`object_mesh(pieces)` gives the whole object as one `trimesh.Trimesh` in the object frame (point clouds for a
geometry feature, the viewer).

``dims`` of each kind, all [m]: box ``(x, y, z)`` edge lengths; cylinder ``(radius, height)``; sphere
``(radius,)``; capsule ``(radius, length)`` with ``length`` end to end; mug ``(radius, height)``; bottle
``(radius, height)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np
import trimesh
from pydantic import field_validator, model_validator

from t2r_toolkit.config import StrictModel
from t2r_toolkit.errors import T2RError

ObjectKind = Literal["box", "cylinder", "sphere", "capsule", "mug", "bottle"]
PieceType = Literal["box", "cylinder", "sphere", "capsule", "mesh"]
_DIMS = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2, "mug": 2, "bottle": 2}
_GEOM_TYPE = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}
LYING_QUAT = (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0)
"""wxyz: +90 deg about x, laying an object's z axis along the world's -y (a capsule on its side)."""


class ObjectConfig(StrictModel):
    """One named object of a task (a config entry): its shape, nominal size, mass and friction."""

    kind: ObjectKind
    dims: tuple[float, ...]
    """[m], meaning per kind (see the module docstring)."""
    mass: float
    """[kg] nominal."""
    friction: float = 1.0
    """Sliding friction coefficient, nominal (MuJoCo takes the larger of the two geoms')."""
    lying: bool = False
    """Rest on the side (object z along world -y) instead of upright."""
    rgba: tuple[float, float, float, float] = (0.85, 0.35, 0.2, 1.0)

    @field_validator("mass", "friction")
    @classmethod
    def _positive(cls, v: float) -> float:
        if v <= 0:
            raise ValueError("must be > 0")
        return v

    @model_validator(mode="after")
    def _check_dims(self) -> ObjectConfig:
        n = _DIMS[self.kind]
        if len(self.dims) != n or min(self.dims) <= 0:
            raise ValueError(f"a {self.kind} takes {n} positive dims, got {list(self.dims)}")
        if self.kind == "capsule" and self.dims[1] <= 2 * self.dims[0]:
            raise ValueError("a capsule's length (end to end) must exceed its diameter")
        return self


CATALOGUE: dict[str, ObjectConfig] = {
    # Sizes fit the LEAP hand (about 1.5x a human hand); masses are those of light household objects.
    "cube": ObjectConfig(kind="box", dims=(0.06, 0.06, 0.06), mass=0.10, rgba=(0.85, 0.35, 0.2, 1)),
    # 1.33x the cube: a size the LEAP teachers never train on (distillation's held-out size, docs/distillation.md)
    "large_cube": ObjectConfig(kind="box", dims=(0.08, 0.08, 0.08), mass=0.15, rgba=(0.85, 0.5, 0.2, 1)),
    "cylinder": ObjectConfig(kind="cylinder", dims=(0.03, 0.10), mass=0.12, rgba=(0.2, 0.55, 0.85, 1)),
    "sphere": ObjectConfig(kind="sphere", dims=(0.035,), mass=0.08, rgba=(0.3, 0.75, 0.35, 1)),
    "capsule": ObjectConfig(kind="capsule", dims=(0.022, 0.14), mass=0.09, lying=True, rgba=(0.8, 0.7, 0.2, 1)),
    "mug": ObjectConfig(kind="mug", dims=(0.04, 0.10), mass=0.20, friction=0.9, rgba=(0.9, 0.9, 0.85, 1)),
    "bottle": ObjectConfig(kind="bottle", dims=(0.033, 0.20), mass=0.25, friction=0.8, rgba=(0.3, 0.6, 0.4, 1)),
    # a whiteboard eraser: the felt face down (-z)
    "eraser": ObjectConfig(kind="box", dims=(0.08, 0.045, 0.03), mass=0.05, friction=0.8, rgba=(0.25, 0.3, 0.6, 1)),
}


def catalogue(*names: str) -> dict[str, ObjectConfig]:
    """The named objects of `CATALOGUE`, in the order given (a task config's ``objects``)."""
    return {n: CATALOGUE[n] for n in names}


@dataclass(frozen=True)
class Piece:
    """One geom of an object, posed in the object frame."""

    type: PieceType
    size: tuple[float, ...]
    """MuJoCo geom size (half sizes; 0s for a mesh)."""
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    mesh: trimesh.Trimesh | None = field(default=None, compare=False, repr=False)
    """For ``type == "mesh"``: the drawn mesh in the piece frame; MuJoCo collides with its convex hull."""

    def trimesh(self) -> trimesh.Trimesh:
        """The piece as a mesh in the object frame."""
        if self.type == "box":
            m = trimesh.creation.box(extents=2 * np.asarray(self.size))
        elif self.type == "cylinder":
            m = trimesh.creation.cylinder(radius=self.size[0], height=2 * self.size[1], sections=32)
        elif self.type == "sphere":
            m = trimesh.creation.icosphere(subdivisions=3, radius=self.size[0])
        elif self.type == "capsule":
            m = trimesh.creation.capsule(height=2 * self.size[1], radius=self.size[0], count=[24, 24])
        else:
            m = self.mesh.copy()
        m.apply_transform(_pose_matrix(self.pos, self.quat))
        return m

    @property
    def volume(self) -> float:
        """Collision volume [m^3] (a mesh's convex hull)."""
        s = self.size
        if self.type == "box":
            return 8 * s[0] * s[1] * s[2]
        if self.type == "cylinder":
            return np.pi * s[0] ** 2 * 2 * s[1]
        if self.type == "sphere":
            return 4 / 3 * np.pi * s[0] ** 3
        if self.type == "capsule":
            return np.pi * s[0] ** 2 * 2 * s[1] + 4 / 3 * np.pi * s[0] ** 3
        return float(self.mesh.convex_hull.volume)


def _pose_matrix(pos, quat) -> np.ndarray:
    T = np.eye(4)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, float))
    T[:3, :3] = R.reshape(3, 3)
    T[:3, 3] = pos
    return T


def object_pieces(kind: ObjectKind, dims: tuple[float, ...]) -> tuple[Piece, ...]:
    """The geoms of an object of ``kind`` and ``dims`` [m] (see the module docstring), in the object frame."""
    if kind == "box":
        return (Piece("box", tuple(d / 2 for d in dims)),)
    if kind == "cylinder":
        return (Piece("cylinder", (dims[0], dims[1] / 2)),)
    if kind == "sphere":
        return (Piece("sphere", (dims[0],)),)
    if kind == "capsule":
        return (Piece("capsule", (dims[0], dims[1] / 2 - dims[0])),)
    if kind == "mug":
        return _mug(*dims)
    if kind == "bottle":
        return _bottle(*dims)
    raise T2RError(f"unknown object kind {kind!r}; expected one of {', '.join(_DIMS)}")


def _mug(radius: float, height: float) -> tuple[Piece, ...]:
    wall, bottom = 0.08 * radius, 0.06 * height
    body = trimesh.util.concatenate([
        trimesh.creation.annulus(r_min=radius - wall, r_max=radius, height=height, sections=32),
        trimesh.creation.cylinder(radius=radius - wall, height=bottom, sections=32,
                                  transform=trimesh.transformations.translation_matrix([0, 0, (bottom - height) / 2])),
    ])
    # handle: half a torus in the x-z plane on the +x side; its hull (a D-shaped slab) is what collides
    ring_r, tube_r = 0.3 * height, 0.1 * radius + 0.002
    theta = np.linspace(0, 2 * np.pi, 13)
    profile = np.column_stack([ring_r + tube_r * np.cos(theta), tube_r * np.sin(theta)])
    handle = trimesh.creation.revolve(profile, angle=np.pi, sections=16)  # y >= 0 half, about z
    handle.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [0, 0, 1]))  # -> x >= 0 half
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # ring into the x-z plane
    return (Piece("mesh", (0, 0, 0), mesh=body),
            Piece("mesh", (0, 0, 0), pos=(radius - wall / 2, 0.0, 0.0), mesh=handle))


def _bottle(radius: float, height: float) -> tuple[Piece, ...]:
    neck = 0.38 * radius
    r_z = [(0, 0), (radius, 0), (radius, 0.62 * height), (neck, 0.82 * height), (neck, height), (0, height)]
    profile = np.array(r_z, float)
    profile[:, 1] -= height / 2
    return (Piece("mesh", (0, 0, 0), mesh=trimesh.creation.revolve(profile, sections=32)),)


def object_mesh(pieces: tuple[Piece, ...]) -> trimesh.Trimesh:
    """The whole object as one mesh in the object frame [m]."""
    return trimesh.util.concatenate([p.trimesh() for p in pieces])


def rest_height(pieces: tuple[Piece, ...], quat=(1.0, 0.0, 0.0, 0.0)) -> float:
    """Height [m] of the object-frame origin above a table it rests on, oriented by ``quat`` (wxyz)."""
    R = _pose_matrix((0, 0, 0), quat)[:3, :3]
    lowest = 0.0
    for p in pieces:
        if p.type == "sphere":  # exact; an icosphere's vertices fall short of the poles
            centre = R @ np.asarray(p.pos)
            lowest = min(lowest, centre[2] - p.size[0])
        else:
            lowest = min(lowest, float((p.trimesh().vertices @ R.T)[:, 2].min()))
    return -lowest


def add_pieces(
    scene: mujoco.MjSpec,
    body: mujoco.MjsBody,
    pieces: tuple[Piece, ...],
    *,
    name: str,
    mass: float,
    friction: float,
    rgba=(0.8, 0.8, 0.8, 1.0),
    condim: int = 4,
) -> tuple[str, ...]:
    """Add ``pieces`` as geoms named ``name``, ``name_1``, ... to ``body``; returns the geom names.

    ``mass`` [kg] is split over the pieces by collision volume. ``condim`` 4 adds torsional friction, which keeps
    a pinched object from spinning about the pinch axis.
    """
    total = sum(p.volume for p in pieces)
    names = []
    for k, p in enumerate(pieces):
        gname = name if k == 0 else f"{name}_{k}"
        geom = body.add_geom(name=gname, type=_GEOM_TYPE[p.type], pos=list(p.pos), quat=list(p.quat), rgba=list(rgba))
        if p.type == "mesh":
            mesh = scene.add_mesh(name=f"{gname}_mesh")
            mesh.uservert = np.asarray(p.mesh.vertices, np.float32).ravel().tolist()
            mesh.userface = np.asarray(p.mesh.faces, np.int32).ravel().tolist()
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX  # an open mesh has no exact volume
            geom.meshname = mesh.name
        else:
            geom.size = list(p.size) + [0.0] * (3 - len(p.size))
        geom.mass = mass * p.volume / total
        geom.friction = [friction, 0.005, 0.0001]
        geom.condim = condim
        names.append(gname)
    return tuple(names)

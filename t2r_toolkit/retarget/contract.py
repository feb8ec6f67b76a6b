"""The retargeter contract: what every retargeter (kinematic, teacher, student, a plugin's) declares, receives and
returns.

A retargeter declares what it `Needs`; the caller (offline: `t2r_toolkit.retarget.offline.run_retargeter`; live:
`t2r collect`) gives it exactly that, one `Observation` per tick, and gets one `RobotTarget` back::

    kind = retargeter_type("kinematic:contact")          # t2r_toolkit.retarget.registry
    retargeter = kind.build(spec, argument=None, geometry=ObjectGeometry.from_spec("cube", object_mjspec))
    target = retargeter.push(Observation(t, hand=frame, object_pose=pose))

A retargeter that needs the future of the demonstration (a teacher: ``Needs(future=True)``) implements
`OfflineRetargeter.retarget_prepared` instead of ``push`` and is refused by the live loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.reference.guards import Status
from t2r_toolkit.types import HandMotionFrame

if TYPE_CHECKING:
    import mujoco

    from t2r_toolkit.demo.prepare import PreparedDemo
    from t2r_toolkit.retarget.offline import RetargetResult

Progress = Callable[[int, int], None]
"""``progress(done, total)``, called while a batch runs."""


@dataclass(frozen=True)
class Needs:
    """What a retargeter asks its caller for (everything off: the hand motion alone)."""

    object_pose: bool = False
    """`Observation.object_pose`: the tracked object pose every tick."""
    object_geometry: bool = False
    """An `ObjectGeometry` when it is built (the task's object, cut from its scene)."""
    human_touch: bool = False
    """`Observation.touch`: the human's binarised touch on the hand's regions every tick."""
    history: int = 1
    """`Observation.history` holds this many observations, the current one last (1: the current one only)."""
    future: bool = False
    """The whole demonstration at once (offline only, e.g. a teacher): `OfflineRetargeter`."""

    def __post_init__(self) -> None:
        if not (isinstance(self.history, int) and self.history >= 1):
            raise T2RError(f"Needs.history must be an int >= 1, got {self.history!r}")

    def describe(self) -> str:
        parts = [name.replace("_", " ") for name in ("object_pose", "object_geometry", "human_touch", "future")
                 if getattr(self, name)]
        if self.history > 1:
            parts.append(f"history {self.history}")
        return ", ".join(parts) or "hand motion"


@dataclass(frozen=True)
class ObjectGeometry:
    """The manipulated object alone: its collision geoms in one body whose frame is the object frame (what
    `Observation.object_pose` places), as MJCF text so that it crosses process boundaries."""

    name: str
    xml: str

    @classmethod
    def from_spec(cls, name: str, spec: mujoco.MjSpec) -> ObjectGeometry:
        return cls(name, spec.to_xml())

    def mjspec(self) -> mujoco.MjSpec:
        import mujoco

        return mujoco.MjSpec.from_string(self.xml)

    def surface_points(self, count: int, *, seed: int = 0) -> np.ndarray:
        """(count, 3) [m] points sampled uniformly on the object's surface, in the object frame."""
        import mujoco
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
    import mujoco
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


@dataclass(frozen=True)
class Observation:
    """Everything a retargeter gets for one tick; the optional parts only when its `Needs` ask for them."""

    t: float
    """[s] the tick's time (the hand-motion frame's)."""
    hand: HandMotionFrame
    """The human hand motion: operator-frame keypoints (21, 3) [m] and T_world_wrist."""
    object_pose: np.ndarray | None = None
    """(7,) T_world_obj [x y z qw qx qy qz]; None when not asked for, or not tracked at this tick."""
    touch: np.ndarray | None = None
    """(K,) bool: the human's touch on the hand's tactile regions (the hand file's region order)."""
    history: tuple[Observation, ...] = ()
    """The last `Needs.history` observations, oldest first, this one last (fewer at the start of a stream)."""


@dataclass(frozen=True)
class RobotTarget:
    """What a retargeter outputs for one frame of human motion."""

    t: float
    """[s] the input frame's time."""
    q: np.ndarray
    """(dof,) [rad] joint targets in the hand file's joint order, always inside the joint limits."""
    base_pose: np.ndarray | None = None
    """(7,) world pose of the base body [x y z qw qx qy qz] (free wrist), None with a fixed wrist."""
    q_base: np.ndarray | None = None
    """(6,) floating-base joint targets (slides x y z [m], hinges x y z [rad]) with a free wrist."""
    timing: Mapping[str, float] = field(default_factory=dict)
    """``total_ms`` (the whole push), ``ik_ms`` (targets + solve), ``iterations``."""
    status: Status = "ok"
    """ok | held (the last output repeated) | rejected (held too long) | reacquired (accepted after a jump)."""
    reason: str | None = None
    """Why the frame was held, rejected or re-acquired."""
    flags: tuple[str, ...] = ()
    """``pinch:FINGER`` (a pinch projection is active), ``collision`` (a collision limit was active)."""
    error_m: float = math.nan
    """[m] largest distance between a keypoint frame and its target after the solve (NaN when held)."""
    contact: np.ndarray | None = None
    """(K,) [0, 1] the retargeter's own prediction of the robot's region contacts, when it makes one."""

    @property
    def held(self) -> bool:
        return self.status in ("held", "rejected")


@runtime_checkable
class Retargeter(Protocol):
    """Streaming retargeter of one hand: one `RobotTarget` per `Observation`."""

    spec: HandSpec
    needs: Needs

    def push(self, obs: Observation) -> RobotTarget:
        ...

    def reset(self) -> None:
        ...


@runtime_checkable
class OfflineRetargeter(Protocol):
    """A retargeter that needs the whole demonstration (``needs.future``)."""

    spec: HandSpec
    needs: Needs

    def retarget_prepared(self, demo: PreparedDemo, *, progress: Progress | None = None) -> RetargetResult:
        ...


Builder = Callable[..., "Retargeter | OfflineRetargeter"]
"""``build(spec, *, argument, geometry) -> retargeter``: ``argument`` is the part after ``NAME:`` (or None),
``geometry`` the `ObjectGeometry` when the retargeter needs it (else None)."""


@dataclass(frozen=True)
class RetargeterType:
    """What a plugin registers with ``register(name, RetargeterType(...))`` in its ``t2r_retargeters`` hook."""

    build: Builder
    needs: Needs = Needs()
    summary: str = ""
    """One line for ``--help`` and ``t2r plugins``."""
    argument: str | None = None
    """The name of the argument after ``NAME:`` (``RUN`` for ``teacher:RUN``), None when it takes none."""
    needs_for: Callable[[str | None], Needs] | None = None
    """The needs of one argument (a run folder's own), when they depend on it; else `needs`."""

    def needs_of(self, argument: str | None) -> Needs:
        return self.needs if self.needs_for is None else self.needs_for(argument)


def resolve_hand(hand: HandSpec | str) -> HandSpec:
    """A hand spec, or a registered hand's by name or alias."""
    if isinstance(hand, HandSpec):
        return hand
    from t2r_toolkit.plugins import get_plugins

    return get_plugins().hands.get(hand)

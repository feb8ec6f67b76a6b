"""The task contract: a `Task` (config + scene builder + named metric) and the `TaskInstance` it builds.

    scene = new_scene()
    inst = get_task("pick").build(scene, object="mug", seed=3)    # table, object, target marker
    attach_hand(scene, spec, prefix="leap/", pos=inst.hand_start_pos_world, touch=inst.object_body)
    model = scene.compile()
    tracker = inst.tracker(model, hands=("leap/",))
    ...  every control step: tracker.update(model, data, t); tracker.completion(), tracker.failed()

**World frame** (every task): z up, metres; the origin is the centre of the table's top surface, so the table top
is at z = ``table.top_z`` = 0 by default; +x points away from the operator, +y to the operator's left. Hands float
above the table on their 6-DoF bases; the task leaves ``hand_start_pos_world`` free for them. Everything a task
adds is named ``task/...`` (`TASK_PREFIX`), so hands attached under any other prefix never clash with it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, ClassVar

import mujoco
import numpy as np
from pydantic import AfterValidator, Field, ValidationError

from t2r_toolkit.config import StrictModel
from t2r_toolkit.errors import ConfigError, T2RError, UnknownNameError
from t2r_toolkit.geometry import quat_mul, yaw_quat
from t2r_toolkit.tasks.camera import Camera, default_camera
from t2r_toolkit.tasks.objects import ObjectConfig, Piece, object_mesh
from t2r_toolkit.tasks.tracker import TASK_PREFIX, TaskTracker

if TYPE_CHECKING:
    import trimesh

TABLE_GEOM = TASK_PREFIX + "table"


def _ordered(r: tuple[float, float]) -> tuple[float, float]:
    if r[0] > r[1]:
        raise ValueError(f"a range is (low, high) with low <= high, got {list(r)}")
    return r


Range = Annotated[tuple[float, float], AfterValidator(_ordered)]
"""A closed interval ``(low, high)``, sampled uniformly; its midpoint is the nominal value."""


class TableConfig(StrictModel):
    top_z: float = 0.0
    """[m] world height of the table's top surface (the world origin sits on it by default)."""
    size_xy: tuple[float, float] = (1.0, 0.8)
    """[m] table top extent along world x (away from the operator) and y."""
    thickness: float = 0.04
    """[m] the top slab; nothing is below it."""
    friction: float = 0.8


class LimitsConfig(StrictModel):
    """Safety limits: crossing one fails the trial (the paper's "safety stop")."""

    fall_below: float = 0.05
    """[m] the object fell off the table when its centre is this far below the table top."""
    max_penetration: float = 0.005
    """[m] deepest allowed hand-table (or hand-fixture) penetration."""
    max_contact_force: float = 60.0
    """[N] largest allowed normal force of any one contact that involves a hand."""
    joint_limit_tolerance: float = 0.05
    """[rad] a hand hinge may exceed its range by (soft limits give a little)."""
    slide_limit_tolerance: float = 0.005
    """[m] the same for a hand's slide joints (a floating base's x, y, z)."""


class TaskConfig(StrictModel):
    """Fields every task config has; a task's own config adds its ranges and goal."""

    table: TableConfig = TableConfig()
    limits: LimitsConfig = LimitsConfig()
    success_level: float = Field(1.0, gt=0.0, le=1.0)
    """`success()` needs ``completion() >= success_level`` (and no failure)."""
    hand_clearance: float = 0.20
    """[m] the suggested hand start is this far above the highest point of the task's objects (clear of the
    fingers of the hands we know, which reach up to 0.1 m below their root body)."""


class ObjectTaskConfig(TaskConfig):
    """A task about one free object on the table: which objects, and how each is randomised."""

    objects: dict[str, ObjectConfig]
    object_xy: tuple[float, float] = (0.0, 0.0)
    """[m] nominal world position of the object on the table."""
    object_xy_jitter: tuple[float, float] = (0.03, 0.03)
    """[m] half-width of the uniform range around ``object_xy``."""
    object_yaw: Range = (-math.pi, math.pi)
    """[rad] about world z."""
    size_scale: Range = (0.9, 1.1)
    """Scales every dimension of the object."""
    mass_scale: Range = (0.8, 1.2)
    friction_scale: Range = (0.8, 1.2)


@dataclass(frozen=True)
class ObjectParams:
    """The object of one instance, as built (after randomisation)."""

    name: str
    """Its name in the task's objects (``cube``, ``mug``, ``bar``, ...)."""
    kind: str
    size: tuple[float, ...]
    """[m] dims, meaning per kind (`t2r_toolkit.tasks.objects`)."""
    mass: float
    """[kg] of the object's body."""
    friction: float
    pose_world: tuple[float, ...]
    """(7,) initial pose of the object body, [x y z qw qx qy qz]."""
    geoms: tuple[str, ...]
    pieces: tuple[Piece, ...] = field(compare=False, repr=False)


@dataclass(frozen=True)
class TableParams:
    top_z: float
    """[m] world height of the table top."""
    size_xy: tuple[float, float]
    """[m] extent along x and y, centred on the world origin."""
    geom: str = TABLE_GEOM


@dataclass(frozen=True)
class SafetyLimits:
    fall_z: float
    """[m] world height below which the object's centre counts as fallen off the table."""
    max_penetration: float
    """[m]"""
    max_contact_force: float
    """[N]"""
    joint_limit_tolerance: float
    """[rad] hinges"""
    slide_limit_tolerance: float
    """[m] slides"""


@dataclass(frozen=True)
class Goal:
    """Base of each task's goal (target region, angle, marked area, displacement)."""


@dataclass(frozen=True)
class TaskInstance:
    """One built scene of a task: what was placed where, the goal and the limits. Make a tracker from it."""

    task: str
    seed: int
    object: ObjectParams
    object_body: str
    """The body a hand manipulates: pass it as ``attach_hand(..., touch=inst.object_body)``."""
    object_joint: str
    """The joint that moves it: a free joint, or the drawer's slide."""
    goal: Goal
    limits: SafetyLimits
    table: TableParams
    fixture_geoms: tuple[str, ...]
    """Static geoms hands must not push into: the table, a board, a cabinet."""
    hand_start_pos_world: tuple[float, float, float]
    """[m] a hand root position above the object and clear of the scene."""
    success_level: float
    tracker_type: type[TaskTracker] = field(repr=False)

    def tracker(self, model: mujoco.MjModel, *, hands: Sequence[str] | None = None,
                object_tracked: bool = False) -> TaskTracker:
        """A fresh tracker for a compiled scene that contains this instance.

        ``hands``: the name prefixes of the hands in the scene (``("leap/",)``) for the hand checks (penetration,
        force, joint limits, reach, release); ``None`` counts every body not named ``task/...`` as a hand.
        ``object_tracked``: the object is put on a tracked pose every step (see `TaskTracker.object_tracked`).
        """
        tracker = self.tracker_type(self, model, hands=hands)
        tracker.object_tracked = object_tracked
        return tracker

    def object_mesh(self) -> trimesh.Trimesh:
        """The object as a mesh [m] in the frame of `object_body`."""
        return object_mesh(self.object.pieces)

    def set_object_pose(self, model: mujoco.MjModel, data: mujoco.MjData, pose_world, *, qvel=None) -> None:
        """Write a free object's pose ``(7,)`` [x y z qw qx qy qz] (and optionally its ``(6,)`` velocity)."""
        j = model.joint(self.object_joint)
        if model.jnt_type[j.id] != int(mujoco.mjtJoint.mjJNT_FREE):
            raise T2RError(f"task {self.task!r}: {self.object_joint!r} is not a free joint")
        data.qpos[j.qposadr[0]:j.qposadr[0] + 7] = pose_world
        data.qvel[j.dofadr[0]:j.dofadr[0] + 6] = 0.0 if qvel is None else qvel


class Sampler:
    """Draws a task's random parameters from one seed in a fixed order; nominal values when not randomising."""

    def __init__(self, seed: int, randomize: bool):
        self.rng = np.random.default_rng(seed)
        self.randomize = randomize

    def uniform(self, r: tuple[float, float]) -> float:
        value = self.rng.uniform(r[0], r[1])  # drawn either way, so the draw order never depends on `randomize`
        return float(value) if self.randomize else 0.5 * (r[0] + r[1])

    def jitter(self, centre: Sequence[float], half: Sequence[float]) -> tuple[float, ...]:
        return tuple(self.uniform((c - h, c + h)) for c, h in zip(centre, half))


class Task(ABC):
    """A manipulation task: a config, a scene builder and a completion metric.

    Subclasses set the class attributes and implement `build`. A task object is immutable; `configured`
    returns a copy with some config fields changed (validated).
    """

    name: ClassVar[str]
    description: ClassVar[str]
    metric: ClassVar[str]
    """What `TaskTracker.completion` measures, in one line."""
    config_type: ClassVar[type[TaskConfig]]

    def __init__(self, config: TaskConfig | None = None):
        self.config = config if config is not None else self.config_type()

    @property
    def objects(self) -> list[str]:
        """The object names `build` accepts (the first is the default)."""
        return list(self.config.objects)  # type: ignore[attr-defined]

    def configured(self, **changes) -> Task:
        """A copy with config fields replaced, e.g. ``task.configured(success_level=0.9)``."""
        try:
            cfg = self.config_type.model_validate({**self.config.model_dump(), **changes})
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(p) for p in err["loc"])
            raise ConfigError(f"task {self.name}", where, err["msg"]) from None
        return type(self)(cfg)

    def object_config(self, object: str | None) -> tuple[str, ObjectConfig]:
        """The named object's config (the default one for ``None``); unknown names list the valid ones."""
        objects = self.config.objects  # type: ignore[attr-defined]
        name = object if object is not None else next(iter(objects))
        if name not in objects:
            raise UnknownNameError(f"object of task {self.name!r}", name, list(objects))
        return name, objects[name]

    @abstractmethod
    def build(self, scene: mujoco.MjSpec, *, object: str | None = None, seed: int, randomize: bool = True
              ) -> TaskInstance:
        """Add the table, the object(s) and markers to ``scene``; draw random parameters from ``seed``."""

    def cameras(self, instance: TaskInstance) -> tuple[Camera, ...]:
        """The cameras robot frames of ``instance`` are rendered from when a recording has none (its first is
        the default); override to place your own. The base: one ``front`` camera on the operator's side."""
        return (default_camera(instance.object.pose_world[:3]),)

    def instruction(self, object: str | None = None) -> str:
        """The task as one sentence for language-conditioned policies (a dataset's task text): the description,
        naming ``object`` where it says "the object"."""
        name, _ = self.object_config(object) if hasattr(self.config, "objects") else (object, None)
        text = self.description
        return text.replace("the object", f"the {name}") if name else text

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, objects={self.objects})"


def add_table(scene: mujoco.MjSpec, cfg: TableConfig) -> TableParams:
    """A static box whose top surface is at ``cfg.top_z``, centred on the world origin."""
    half = [cfg.size_xy[0] / 2, cfg.size_xy[1] / 2, cfg.thickness / 2]
    scene.worldbody.add_geom(name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=half,
                             pos=[0, 0, cfg.top_z - cfg.thickness / 2], rgba=[0.55, 0.45, 0.35, 1],
                             friction=[cfg.friction, 0.005, 0.0001])
    return TableParams(top_z=cfg.top_z, size_xy=tuple(cfg.size_xy))


def add_marker(scene: mujoco.MjSpec, name: str, *, type: mujoco.mjtGeom, size, pos, rgba) -> str:
    """A drawn-only geom (no collisions, no mass) on the world body: target regions, marked areas."""
    scene.worldbody.add_geom(name=name, type=type, size=list(size), pos=list(pos), rgba=list(rgba),
                             contype=0, conaffinity=0, group=1)
    return name


OBJECT_BODY = TASK_PREFIX + "object"
OBJECT_JOINT = TASK_PREFIX + "object_free"


def add_free_object(scene: mujoco.MjSpec, cfg: ObjectTaskConfig, name: str, sampler: Sampler, *,
                    xy: tuple[float, float] | None = None) -> ObjectParams:
    """Add the object ``name`` of ``cfg`` on a free joint, resting on the table at a randomised pose.

    Draws, in order: x, y (around ``xy`` or ``cfg.object_xy``), yaw, size scale, mass scale, friction scale.
    """
    from t2r_toolkit.tasks.objects import LYING_QUAT, add_pieces, object_pieces, rest_height

    ocfg = cfg.objects[name]
    x, y = sampler.jitter(xy if xy is not None else cfg.object_xy, cfg.object_xy_jitter)
    yaw = sampler.uniform(cfg.object_yaw)
    scale = sampler.uniform(cfg.size_scale)
    mass = ocfg.mass * sampler.uniform(cfg.mass_scale)
    friction = ocfg.friction * sampler.uniform(cfg.friction_scale)
    dims = tuple(d * scale for d in ocfg.dims)
    pieces = object_pieces(ocfg.kind, dims)
    rest = np.asarray(LYING_QUAT) if ocfg.lying else np.array([1.0, 0, 0, 0])
    quat = quat_mul(yaw_quat(yaw), rest)
    z = cfg.table.top_z + rest_height(pieces, rest)
    body = scene.worldbody.add_body(name=OBJECT_BODY, pos=[x, y, z], quat=quat.tolist())
    body.add_freejoint(name=OBJECT_JOINT)
    geoms = add_pieces(scene, body, pieces, name=TASK_PREFIX + name, mass=mass, friction=friction, rgba=ocfg.rgba)
    return ObjectParams(name=name, kind=ocfg.kind, size=dims, mass=mass, friction=friction,
                        pose_world=(x, y, z, *map(float, quat)), geoms=geoms, pieces=pieces)


def object_top_z(obj: ObjectParams) -> float:
    """[m] world height of the highest point of a free object at its initial pose."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(obj.pose_world[3:], float))
    verts = object_mesh(obj.pieces).vertices @ R.reshape(3, 3).T
    return float(obj.pose_world[2] + verts[:, 2].max())


def hand_start(cfg: TaskConfig, xy: Sequence[float], top_z: float) -> tuple[float, float, float]:
    """The suggested hand root position: above ``xy``, ``cfg.hand_clearance`` over ``top_z`` [m]."""
    return (float(xy[0]), float(xy[1]), float(top_z + cfg.hand_clearance))


def safety_limits(cfg: TaskConfig) -> SafetyLimits:
    lim = cfg.limits
    return SafetyLimits(fall_z=cfg.table.top_z - lim.fall_below, max_penetration=lim.max_penetration,
                        max_contact_force=lim.max_contact_force, joint_limit_tolerance=lim.joint_limit_tolerance,
                        slide_limit_tolerance=lim.slide_limit_tolerance)


def get_task(name: str) -> Task:
    """A registered task by name (built-ins and plugins)."""
    from t2r_toolkit.plugins import get_plugins

    return get_plugins()["tasks"].get(name)

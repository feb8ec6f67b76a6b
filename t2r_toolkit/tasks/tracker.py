"""The tracker contract: follow one trial step by step, score it, and stop it on a safety violation.

A `TaskTracker` is made by `TaskInstance.tracker(model, hands=...)` and fed every control step with
``update(model, data, t)``. It keeps what its metric needs and answers `completion()` (in [0, 1]), `stage`,
`details()`, `failed()` (why the trial failed, or ``None``) and `success()`. The checks every task shares live
here: the object falling off the table, hand-fixture penetration, contact force and hand joint limits. The
hand checks find a hand's bodies by the name prefix it was attached under, so they work for any robot hand and
for the simulated human hand alike. A failure is latched: from then on `update` changes nothing, so a trial that
ended in a safety stop keeps the completion it had reached when it stopped.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError

TASK_PREFIX = "task/"
"""Everything a task adds to a scene is named ``task/...``; bodies under any other prefix are hands."""


class TaskInstance(Protocol):
    """What a tracker reads of the task instance it follows (`t2r_toolkit.tasks.base.TaskInstance` has it)."""

    task: str
    object_body: str
    object_joint: str
    table: Any
    fixture_geoms: tuple[str, ...]
    limits: Any
    success_level: float


@dataclass(frozen=True)
class TaskStatus:
    """A snapshot of a tracker, for logs and the viewer."""

    t: float
    """[s] time of the last update."""
    completion: float
    stage: str
    failed: str | None
    success: bool
    details: dict[str, float] = field(default_factory=dict)


class TaskTracker(ABC):
    """Follows one trial of a `TaskInstance` in a compiled scene."""

    object_tracked: bool = False
    """The object is put on a tracked pose every step (reconstruction in tracked mode, the live loop): its fall is
    the tracker's and the forces on it are the constraint solver pushing the hand out of an object forced into
    it (thousands of newtons), so neither is checked; the hand's penetration of fixtures and its joint limits
    still are."""

    def __init__(self, instance: TaskInstance, model: mujoco.MjModel, *, hands: Sequence[str] | None = None):
        self.instance = instance
        self.model = model
        self.t = math.nan
        self._failure: str | None = None
        body_names = [model.body(i).name for i in range(model.nbody)]
        self.object_body_id = self._id(mujoco.mjtObj.mjOBJ_BODY, instance.object_body)
        self.object_joint_id = self._id(mujoco.mjtObj.mjOBJ_JOINT, instance.object_joint)
        self.object_geoms = np.flatnonzero(model.geom_bodyid == self.object_body_id)
        self.object_geom_mask = model.geom_bodyid == self.object_body_id
        self.table_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, instance.table.geom)
        self.fixture_geoms = np.array([self._id(mujoco.mjtObj.mjOBJ_GEOM, g) for g in instance.fixture_geoms])
        self.fixture_mask = np.zeros(model.ngeom, bool)
        self.fixture_mask[self.fixture_geoms] = True
        self.free_object = model.jnt_type[self.object_joint_id] == int(mujoco.mjtJoint.mjJNT_FREE)

        hand_body = np.zeros(model.nbody, bool)
        if hands is None:
            hand_body[1:] = [not n.startswith(TASK_PREFIX) for n in body_names[1:]]
        else:
            for prefix in hands:
                match = np.array([n.startswith(prefix) for n in body_names])
                if not match.any():
                    found = sorted({n.split("/")[0] + "/" for n in body_names if "/" in n} - {TASK_PREFIX})
                    raise T2RError(f"no body named {prefix!r}... in the model; prefixes in the scene: "
                                   f"{', '.join(found) or '(none)'}")
                hand_body |= match
        self.hands = tuple(hands) if hands is not None else None
        self.hand_geom_mask = hand_body[model.geom_bodyid]
        self.hand_geoms = np.flatnonzero(self.hand_geom_mask)
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        self.hand_joints = np.array([j for j in range(model.njnt) if hand_body[model.jnt_bodyid[j]]
                                     and model.jnt_limited[j] and int(model.jnt_type[j]) in kinds], int)
        self._force = np.zeros(6)

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise T2RError(f"task {self.instance.task!r}: no {kind.name[6:].lower()} {name!r} in the model; "
                           "compile the scene this instance was built into")
        return i

    # -- the trial -------------------------------------------------------------------------------------------
    def update(self, model: mujoco.MjModel, data: mujoco.MjData, t: float) -> None:
        """Take in the scene state after a control step at time ``t`` [s] (after `mj_step` or `mj_forward`)."""
        if self._failure is not None:
            return
        self.t = t
        self._failure = self._check_safety(model, data) or self._update(model, data)

    @abstractmethod
    def _update(self, model: mujoco.MjModel, data: mujoco.MjData) -> str | None:
        """Advance the metric; return why the trial failed, if the task's own rules say it did."""

    @abstractmethod
    def completion(self) -> float:
        """Task completion in [0, 1], the paper's metric."""

    @property
    @abstractmethod
    def stage(self) -> str:
        """A short name of where the trial is (``reach``, ``held``, ``wiping``, ...)."""

    def details(self) -> dict[str, float]:
        """The numbers behind the metric (angles [rad], distances [m], counts)."""
        return {}

    def failed(self) -> str | None:
        """Why the trial failed (dropped object, safety stop), or ``None``."""
        return self._failure

    def success(self) -> bool:
        return self._failure is None and self.completion() >= self.instance.success_level - 1e-9

    def status(self) -> TaskStatus:
        return TaskStatus(self.t, self.completion(), self.stage, self._failure, self.success(), self.details())

    # -- scene queries -------------------------------------------------------------------------------------
    def object_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) [m] and orientation wxyz (4,) of the object body."""
        return data.xpos[self.object_body_id].copy(), data.xquat[self.object_body_id].copy()

    def _pairs(self, data: mujoco.MjData, mask_a: np.ndarray, mask_b: np.ndarray) -> np.ndarray:
        """Indices of the active contacts between a geom of ``mask_a`` and one of ``mask_b``."""
        n = data.ncon
        if n == 0:
            return np.zeros(0, int)
        g = data.contact.geom[:n]
        hit = (mask_a[g[:, 0]] & mask_b[g[:, 1]]) | (mask_a[g[:, 1]] & mask_b[g[:, 0]])
        return np.flatnonzero(hit & (data.contact.exclude[:n] == 0))

    def normal_force(self, model: mujoco.MjModel, data: mujoco.MjData, mask_a, mask_b) -> float:
        """Sum of the normal forces [N] of the contacts between the two geom sets."""
        total = 0.0
        for i in self._pairs(data, mask_a, mask_b):
            if data.contact.efc_address[i] >= 0:
                mujoco.mj_contactForce(model, data, int(i), self._force)
                total += self._force[0]
        return total

    def hand_touches_object(self, data: mujoco.MjData) -> bool:
        return len(self._pairs(data, self.hand_geom_mask, self.object_geom_mask)) > 0

    def object_gap(self, model: mujoco.MjModel, data: mujoco.MjData, geoms: Sequence[int], distmax: float = 0.05
                   ) -> float:
        """Smallest signed distance [m] between the object and ``geoms`` (``distmax`` when farther)."""
        gap = distmax
        for a in self.object_geoms:
            for b in geoms:
                gap = min(gap, mujoco.mj_geomDistance(model, data, int(a), int(b), distmax, None))
        return gap

    def hand_within(self, model: mujoco.MjModel, data: mujoco.MjData, distance: float) -> bool:
        """Whether some hand geom is within ``distance`` [m] of the object (or touching it)."""
        if len(self.hand_geoms) == 0:
            return False
        if self.hand_touches_object(data):
            return True
        rb = model.geom_rbound
        for a in self.object_geoms:
            centre_gap = np.linalg.norm(data.geom_xpos[self.hand_geoms] - data.geom_xpos[a], axis=1)
            near = self.hand_geoms[centre_gap - rb[self.hand_geoms] - rb[a] < distance]  # bounding spheres first
            for b in near:
                if mujoco.mj_geomDistance(model, data, int(a), int(b), distance, None) < distance:
                    return True
        return False

    # -- the shared failure checks -------------------------------------------------------------------------
    def _check_safety(self, model: mujoco.MjModel, data: mujoco.MjData) -> str | None:
        lim = self.instance.limits
        if self.free_object and not self.object_tracked:
            z = data.xpos[self.object_body_id, 2]
            if z < lim.fall_z:
                return f"object dropped: it fell off the table (centre at z = {z:.3f} m)"
        if len(self.hand_geoms) == 0:
            return None
        for i in self._pairs(data, self.hand_geom_mask, self.fixture_mask):
            depth = -data.contact.dist[i]
            if depth > lim.max_penetration:
                g1, g2 = data.contact.geom[i]
                return (f"safety stop: {model.geom(int(g1)).name!r} penetrates {model.geom(int(g2)).name!r} by "
                        f"{depth * 1000:.1f} mm (limit {lim.max_penetration * 1000:.1f} mm)")
        other = ~self.hand_geom_mask & ~self.object_geom_mask if self.object_tracked else ~self.hand_geom_mask
        for i in self._pairs(data, self.hand_geom_mask, other):
            if data.contact.efc_address[i] < 0:
                continue
            mujoco.mj_contactForce(model, data, int(i), self._force)
            if self._force[0] > lim.max_contact_force:
                g1, g2 = data.contact.geom[i]
                return (f"safety stop: contact force {self._force[0]:.1f} N between {model.geom(int(g1)).name!r} "
                        f"and {model.geom(int(g2)).name!r} (limit {lim.max_contact_force:.1f} N)")
        if len(self.hand_joints):
            q = data.qpos[model.jnt_qposadr[self.hand_joints]]
            lo, hi = model.jnt_range[self.hand_joints].T
            slide = model.jnt_type[self.hand_joints] == int(mujoco.mjtJoint.mjJNT_SLIDE)
            tol = np.where(slide, lim.slide_limit_tolerance, lim.joint_limit_tolerance)
            bad = np.flatnonzero((q < lo - tol) | (q > hi + tol))
            if len(bad):
                k = bad[0]
                unit = "m" if slide[k] else "rad"
                return (f"safety stop: joint {model.joint(int(self.hand_joints[k])).name!r} at {q[k]:+.3f} {unit} "
                        f"is outside its range [{lo[k]:+.3f}, {hi[k]:+.3f}] {unit}")
        return None

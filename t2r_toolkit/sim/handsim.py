"""One robot hand in one task scene: the hand + object simulation every stage that simulates shares.

`HandObjectScene` compiles the scene (the task's table and object, the hand on its floating base at the world origin,
its region sensors counting only contacts with the object) and knows, from the model alone, how to drive the hand,
hold the object on a pose, read the object's pose and the regions' forces. Its methods take state arrays of N worlds
(``qpos (N, nq)``, ``ctrl (N, nu)``, ``sensordata (N, nsensordata)``), so one code path serves one `mujoco.MjData`
(N = 1: `Reconstructor`, the live loop, replay) and a `mujoco.batch.Batch`'s bound arrays (the teacher's N envs):

    scene = HandObjectScene(spec, build)              # build(scene) -> TaskInstance
    scene.set_targets(data.ctrl[None], q, q_base)     # hand joints clipped to their limits, then the base
    scene.hold(data.qpos[None], data.qvel[None], scene.object_q(pose))
    forces = scene.region_forces(data.sensordata[None])[0]        # (K,) [N]
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.model import BASE_JOINTS, HandModel
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.sim.scene import attach_hand, new_scene

ROBOT_PREFIX = "robot/"
"""Where the hand is attached in a hand + object scene."""
LAYOUT = ("nq", "nv", "nu", "na", "nbody", "njnt", "ngeom", "nsensordata", "neq", "nmocap")
"""Model sizes that scenes stepped in one batch must share."""


class HandObjectScene:
    """A compiled hand + task scene and the addresses a simulation of it needs (see the module docstring)."""

    def __init__(self, spec: HandSpec, build_task: Callable, *, prefix: str = ROBOT_PREFIX):
        scene = new_scene()
        self.instance = build_task(scene)
        attach_hand(scene, spec, prefix=prefix, touch=self.instance.object_body)
        self.spec, self.prefix = spec, prefix
        self.model = model = scene.compile()
        self.hand = HandModel(spec, model, prefix=prefix)
        if not self.hand.floating:
            raise T2RError(f"hand {spec.name!r} was built without a floating base")
        base = [model.joint(prefix + n).id for n in BASE_JOINTS]
        self.q_adr = np.r_[self.hand.qpos_adr, model.jnt_qposadr[base]].astype(int)
        """(dof + 6,) qpos addresses of the hand joints, then the base."""
        self.v_adr = np.r_[self.hand.dof_adr, model.jnt_dofadr[base]].astype(int)
        self.actuators = self.hand.actuator_ids.astype(int)
        self.lower = np.r_[self.hand.lower, np.full(len(BASE_JOINTS), -np.inf)]
        self.upper = np.r_[self.hand.upper, np.full(len(BASE_JOINTS), np.inf)]
        joint = model.joint(self.instance.object_joint)
        kind = int(model.jnt_type[joint.id])
        self.object_free = kind == int(mujoco.mjtJoint.mjJNT_FREE)
        if not self.object_free and kind != int(mujoco.mjtJoint.mjJNT_SLIDE):
            raise T2RError(f"the object joint {self.instance.object_joint!r} must be free or a slide")
        qa, va = int(joint.qposadr[0]), int(joint.dofadr[0])
        self.object_qadr = np.arange(qa, qa + (7 if self.object_free else 1))
        self.object_vadr = np.arange(va, va + (6 if self.object_free else 1))
        self.object_body = model.body(self.instance.object_body).id
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        # a slide (drawer): the tracked body moves along the joint axis from its pose at the joint's zero
        self.slide = np.concatenate([data.xpos[self.object_body], data.xaxis[joint.id], [data.qpos[qa]],
                                     data.xquat[self.object_body]])
        """(11,) slide object: body position at q0 (3), joint axis (3), q0, body orientation wxyz (4)."""

    @property
    def regions(self) -> tuple[str, ...]:
        return tuple(self.hand.region_names)

    def substeps(self, rate_hz: float) -> int:
        """Physics steps per control step at ``rate_hz``."""
        return max(1, round(1.0 / (rate_hz * self.model.opt.timestep)))

    # -- the hand ---------------------------------------------------------------------------------------------
    def clip(self, q_full: np.ndarray) -> np.ndarray:
        """(..., dof + 6) targets with the hand joints clipped to their limits (the base is not limited)."""
        return np.clip(q_full, self.lower, self.upper)

    def set_targets(self, ctrl: np.ndarray, q_full: np.ndarray, rows=slice(None)) -> np.ndarray:
        """Write the clipped targets ``q_full`` (n, dof + 6) to the position actuators of worlds ``rows``."""
        target = self.clip(q_full)
        ctrl[rows, self.actuators] = target
        return target

    def place_hand(self, qpos: np.ndarray, ctrl: np.ndarray, q_full: np.ndarray, rows=slice(None)) -> None:
        """Put the hand of worlds ``rows`` at the clipped ``q_full`` (n, dof + 6), its actuators aiming there."""
        q = self.clip(q_full)
        qpos[rows, self.q_adr] = q
        ctrl[rows, self.actuators] = q

    # -- the object -------------------------------------------------------------------------------------------
    def object_q(self, pose: np.ndarray, slide: np.ndarray | None = None) -> np.ndarray:
        """The object's joint coordinates (..., 7 | 1) that put it on ``pose`` (..., 7): a free joint's unit pose,
        a slide's opening along its axis (``slide``: per-world `slide` rows, default this scene's)."""
        pose = np.asarray(pose, float)
        if self.object_free:
            q = pose.copy()
            q[..., 3:] /= np.linalg.norm(q[..., 3:], axis=-1, keepdims=True)
            return q
        s = self.slide if slide is None else slide
        return (s[..., 6] + np.sum((pose[..., :3] - s[..., :3]) * s[..., 3:6], axis=-1))[..., None]

    def hold_q(self, pose: np.ndarray) -> np.ndarray:
        """`object_q` of one pose (7,) with the same arithmetic and less overhead (once per frame in a loop)."""
        if not self.object_free:
            return self.object_q(pose)
        q = np.array(pose, float)
        quat = q[3:]
        quat /= np.sqrt(np.add.reduce(quat * quat))  # np.linalg.norm(axis=-1)'s arithmetic
        return q

    def hold(self, qpos: np.ndarray, qvel: np.ndarray, object_q: np.ndarray, rows=slice(None)) -> None:
        """Hold the object of worlds ``rows`` at ``object_q`` (n, 7 | 1) with zero velocity."""
        qpos[rows, self.object_qadr] = object_q
        qvel[rows, self.object_vadr] = 0.0

    def object_pose(self, qpos: np.ndarray, slide: np.ndarray | None = None) -> np.ndarray:
        """(n, 7) world poses of the object of ``qpos`` (n, nq) (``slide``: per-world rows, default this scene's)."""
        q = qpos[:, self.object_qadr]
        if self.object_free:
            return q.copy()
        s = np.broadcast_to(self.slide if slide is None else slide, (len(q), 11))
        return np.concatenate([s[:, :3] + s[:, 3:6] * (q[:, 0] - s[:, 6])[:, None], s[:, 7:]], axis=1)

    def object_velocity(self, qvel: np.ndarray, slide: np.ndarray | None = None) -> np.ndarray:
        """(n, 6) linear then angular velocity of the object (a slide: along its axis)."""
        v = qvel[:, self.object_vadr]
        if self.object_free:
            return v.copy()
        s = np.broadcast_to(self.slide if slide is None else slide, (len(v), 11))
        return np.concatenate([s[:, 3:6] * v, np.zeros((len(v), 3))], axis=1)

    # -- touch ------------------------------------------------------------------------------------------------
    def region_forces(self, sensordata: np.ndarray) -> np.ndarray:
        """(n, K) [N] the net contact force on each tactile region (contacts with the object only)."""
        return self.hand.region_forces(sensordata)

    def same_layout(self, other: HandObjectScene) -> list[str]:
        """The model sizes in which ``other`` differs (empty: they can share one batch)."""
        return [f"{k} {getattr(other.model, k)} vs {getattr(self.model, k)}" for k in LAYOUT
                if getattr(other.model, k) != getattr(self.model, k)]

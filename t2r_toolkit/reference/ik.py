"""The kinematic reference (paper §III-A): human hand keypoints -> robot joint targets ``q_ref`` by mink IK.

Works for any hand file, driven only by its declarations: one position target per declared keypoint
correspondence (weighted), the wrist as a 6-DoF task on the floating base through the hand's mount,
a posture task, joint limits, and velocity-damper limits that keep different fingers (and fingers and
palm, the hand and an optional object, the hand and the scene's fixtures) apart. Every frame is warm-started from
the last solution.

Frames (see ``docs/retargeting.md``)::

    human keypoints  p_k       (21, 3) [m] in the operator (wrist) frame
    hand file mount  T_wrist_base          pose of the base body in the operator frame
    fixed wrist      target_k = T_ik_base0 · inv(T_wrist_base) · (s p_k)     (the IK world is the hand's)
    free wrist       target_k = T_world_wrist · (s p_k);  base task: T_world_wrist · T_wrist_base

    ref = KinematicReference(get_plugins().hands.get("leap"), RetargetOptions(wrist="fixed"))
    step = ref.step(keypoints_wrist)          # StepResult: q (dof,), iterations, error_m, ...
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import mink
import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import (
    base_joints_from_pose,
    body_matrix,
    invert,
    matrix_to_pose,
    pose_to_matrix,
    root_pose_from_base_joints,
)
from t2r_toolkit.hands.mimic import Couplings
from t2r_toolkit.hands.model import BASE_JOINTS, HandModel, hand_mjspec
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.reference.avoidance import avoidance_limit, link_geoms
from t2r_toolkit.reference.collision import collision_groups
from t2r_toolkit.reference.fixtures import Fixtures
from t2r_toolkit.reference.limits import ContactAvoidanceLimit, KeypointTask
from t2r_toolkit.reference.options import RetargetOptions
from t2r_toolkit.reference.seeds import SeedTable
from t2r_toolkit.reference.solver import FIX_STEP_FRACTION, LevenbergMarquardt
from t2r_toolkit.reference.surface import ObjectSurface, add_object, tip_surface_points
from t2r_toolkit.sim.objects import FIXTURE_BODY, OBJECT_BODY

log = logging.getLogger(__name__)

THUMB_TIP = 4
FINGER_TIPS = {8: "index", 12: "middle", 16: "ring", 20: "little"}
TIPS = (THUMB_TIP, *FINGER_TIPS)
"""MANO indices of the five fingertips."""
SURFACE_SITE_PREFIX = "t2r_surface_"
PENETRATION_TOLERANCE = 2e-4
"""[m] a frame that ends deeper than this in a pair it avoids gets more iterations with fresh collision rows."""


# -- the IK ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StepResult:
    """One solved frame of the kinematic reference."""

    q: np.ndarray
    """(dof,) [rad] joint targets in the hand file's joint order, inside the joint limits."""
    q_base: np.ndarray | None
    """(6,) floating-base joints (free wrist) or None."""
    base_pose: np.ndarray | None
    """(7,) world pose of the base body (free wrist) or None."""
    iterations: int
    error_m: float
    """Largest distance [m] between a fingertip frame and its target after the solve (all weighted keypoints when
    the hand file maps no fingertip)."""
    ik_ms: float
    collision_rows: int
    pinch: dict[str, float] = field(default_factory=dict)
    """Finger -> pinch blend (0 = plain target, 1 = closed onto the thumb), for fingers with a blend > 0."""
    contact: dict[str, float] = field(default_factory=dict)
    """Finger -> contact-target blend (0 = plain target, 1 = on the object), for fingers with a blend > 0."""


class KinematicReference(LevenbergMarquardt):
    """mink IK from human keypoints to one hand, built once per hand and option set."""

    def __init__(self, spec: HandSpec, options: RetargetOptions | None = None, *,
                 obstacle: mujoco.MjSpec | str | Path | None = None, fixtures: mujoco.MjSpec | None = None):
        self.options = opt = (options or RetargetOptions()).resolved(spec)
        if opt.keypoints == "tips":
            tips = [kp for kp in spec.keypoints if kp.human in TIPS]
            if not tips:
                raise T2RError(f"{spec.file.name}: keypoints: no fingertip correspondence (MANO 4, 8, 12, 16, 20) "
                               "for keypoints='tips'")
            spec = spec.model_copy(update={"keypoints": tips})  # keeps the file it was read from
        self.spec = spec
        """The hand file, with only the correspondences in use."""
        if not spec.keypoints:
            raise T2RError(f"{spec.file.name}: keypoints: the hand file declares no keypoint correspondences")
        self.free = opt.wrist == "free"
        self.floating = self.free and math.isfinite(opt.wrist_cost)
        """The IK model carries the floating base (a free wrist with a finite wrist cost)."""
        mj = hand_mjspec(spec, base="floating" if self.floating else "fixed")
        if opt.tip_offset == "surface":
            self._add_surface_sites(mj)
        if obstacle is not None:
            add_object(mj, obstacle)
        self.fixtures = None if fixtures is None else Fixtures(fixtures, opt.fixture_clearance_m)
        """The scene's static fixtures (world frame), kept ``fixture_clearance_m`` clear of, or None."""
        if self.fixtures is not None:
            self.fixtures.add_to(mj)
        try:
            model = mj.compile()
        except ValueError as exc:
            raise T2RError(f"{spec.file.name}: model: the IK model does not compile: {exc}") from None
        self.model = model
        self.hand = HandModel(spec, model)
        self.object_mocap = self.fixture_mocap = -1
        if obstacle is not None:
            self.object_mocap = int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)])
        if self.fixtures is not None:
            self.fixture_mocap = int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                                          FIXTURE_BODY)])
        self.surface: ObjectSurface | None = None
        if opt.contact_targets:
            if obstacle is None:
                raise T2RError("contact_targets need the object: pass obstacle=... (an MJCF or MjSpec of the object) "
                               "and its pose with every frame")
            self.surface = ObjectSurface(obstacle)
        self.human_index = np.array([kp.human for kp in spec.keypoints])
        self._rows_of_human = {int(h): r for r, h in enumerate(self.human_index)}
        """human keypoint index -> row of the targets (the pinch projection looks rows up by keypoint)."""
        self._pinch_tips = [h for h in FINGER_TIPS if h in self._rows_of_human]
        """MANO indices of the fingertips the pinch projection may close onto the thumb."""
        self.frames = self._frames()
        self.configuration = mink.Configuration(model)
        data = self.configuration.data

        # rest pose (posture target): the model's qpos0, hand joints inside their limits, base at the origin
        self.q_rest = model.qpos0.copy()
        self.q_rest[self.hand.qpos_adr] = np.clip(self.q_rest[self.hand.qpos_adr], self.hand.lower, self.hand.upper)
        self.configuration.update(self.q_rest)
        base = self.hand.base_body_id
        self.T_wrist_base = spec.base.mount.matrix()
        self.T_ik_base0 = body_matrix(data, base)
        self.T_ik_wrist0 = self.T_ik_base0 @ invert(self.T_wrist_base)
        """Fixed wrist: the operator frame in the IK world."""
        self.root_body = int(model.body_rootid[base])
        T_root = body_matrix(data, self.root_body)
        self.T_root_base = invert(T_root) @ self.T_ik_base0
        parent = model.body_parentid[self.root_body]
        self.T_root0 = invert(body_matrix(data, parent)) @ T_root  # rest pose of the root in its parent
        tips = self.keypoint_positions()
        self.hand_length = float(np.max(np.linalg.norm(tips - self.T_ik_wrist0[:3, 3], axis=1)))
        """[m] wrist to the farthest keypoint frame at rest: keypoint errors are costed in hand lengths."""

        weights = np.array([kp.weight for kp in spec.keypoints])
        self._weights = weights
        costs = weights / self.hand_length
        if opt.fused_tasks:
            self.keypoint_tasks: list[mink.Task] = [KeypointTask(model, self.frames, costs, opt.lm_damping)]
        else:
            names = {"site": mujoco.mjtObj.mjOBJ_SITE, "body": mujoco.mjtObj.mjOBJ_BODY}
            self.keypoint_tasks = [mink.FrameTask(mujoco.mj_id2name(model, names[kind], i), kind, position_cost=c,
                                                  orientation_cost=0.0, lm_damping=opt.lm_damping)
                                   for (kind, i), c in zip(self.frames, costs)]
        posture_cost = np.full(model.nv, opt.posture_cost)
        if self.floating:
            posture_cost[model.jnt_dofadr[[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in BASE_JOINTS]]] = 0
        self.posture = mink.PostureTask(model, cost=posture_cost)
        self.posture.set_target(self.q_rest)
        self.tasks: list[mink.Task] = list(self.keypoint_tasks)
        self._posture_w2: np.ndarray | None = None
        if opt.fused_tasks and model.nq == model.nv:  # hinges and slides: the posture error is q - q_rest
            self._posture_w2 = posture_cost**2
        else:
            self.tasks.append(self.posture)
        self.base_task = None
        if self.floating:
            wrist = opt.wrist_cost * max(weights.max(), 1e-9)
            self.base_task = mink.FrameTask(spec.base.body, "body", position_cost=wrist / self.hand_length,
                                            orientation_cost=wrist)
            self.tasks.append(self.base_task)
        self.couplings = Couplings.of(model)
        """Mimic joints as a reduction: the QP moves the independent joints only, the mimic ones follow exactly."""
        if model.neq and self.couplings is None:
            self.tasks.append(mink.EqualityConstraintTask(model, cost=1e3))  # couplings the reduction cannot take
        self._couple(self.q_rest)
        self.posture.set_target(self.q_rest)
        self.groups = collision_groups(model, base, skip_bodies=self._object_bodies())
        self.collision = self._collision_limit()
        self._finger_parts = self._fingers()
        self._weighted_rows = np.array([r for r, kp in enumerate(spec.keypoints) if kp.weight > 0], int)
        self._keypoint_error: np.ndarray | None = None
        self._middle = self.q_rest.copy()
        self._middle[self.hand.qpos_adr] = 0.5 * (self.hand.lower + self.hand.upper)
        """qpos with the hand joints mid-range: a cold start's first retry for a finger that ends short."""
        self.seeds = SeedTable(model, self.q_rest, self.hand.qpos_adr, self.hand.lower, self.hand.upper, self.frames,
                               self._finger_parts, base, weights, self.couplings, palm=self.groups.palm)
        """Cold-start seeds: per finger, the nearest of many FK samples."""
        tips = [r for r, kp in enumerate(spec.keypoints) if kp.human in TIPS and kp.weight > 0]
        names = {THUMB_TIP: "thumb", **FINGER_TIPS}
        self._contact_rows = [(r, int(spec.keypoints[r].human), names[int(spec.keypoints[r].human)]) for r in tips
                              if self.frames[r][0] == "site" and mujoco.mj_id2name(
                                  model, mujoco.mjtObj.mjOBJ_SITE, self.frames[r][1]).startswith(SURFACE_SITE_PREFIX)]
        """(target row, human keypoint, finger) of the fingertips that contact targets may move."""
        self._tip_rows = np.array(tips, int)
        self._last_links = self._finger_last_links() if self.surface is not None else {}
        """finger -> collision geoms of the link that carries its fingertip frame (and its children): the part of a
        finger on its contact target that may enter the object."""
        self._error_rows = np.array(tips or [r for r, kp in enumerate(spec.keypoints) if kp.weight > 0], int)

        # joint limits as bounds on the step (hinges and slides; a bound of 1e30 is none)
        self._qlo, self._qhi = np.full(model.nv, -1e30), np.full(model.nv, 1e30)
        scalar = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        for j in range(model.njnt):
            if model.jnt_limited[j] and int(model.jnt_type[j]) in scalar:
                self._qlo[model.jnt_dofadr[j]], self._qhi[model.jnt_dofadr[j]] = model.jnt_range[j]
        self._dof_qpos = np.array([model.jnt_qposadr[model.dof_jntid[v]] for v in range(model.nv)])
        self._dof_is_qpos = model.nq == model.nv and np.array_equal(self._dof_qpos, np.arange(model.nv))
        self._some_unweighted = len(self._weighted_rows) < len(spec.keypoints)
        self._rows_at: tuple[bytes, tuple] | None = None
        """The collision rows' configuration (qpos, mocap bytes) and the rows (see `_collision_rows`)."""
        self.collision_rows = 0
        self._q_rest_dof = self.q_rest[self._dof_qpos]
        self._no_rows = np.zeros((0, model.nv))
        self._max_step = np.full(model.nv, opt.max_step)
        if self.floating:
            self._base_lo, self._base_hi = model.jnt_range[model.dof_jntid[self._base_dofs()]].T.copy()
        elif self.free:  # the base joints' ranges, from the floating model the outputs refer to
            floating = hand_mjspec(spec, base="floating").compile()
            ids = [mujoco.mj_name2id(floating, mujoco.mjtObj.mjOBJ_JOINT, n) for n in BASE_JOINTS]
            self._base_lo, self._base_hi = floating.jnt_range[ids].T.copy()
        self.base_qpos_adr = self.hand.base_qpos_adr
        self.reset()

    # -- construction helpers --
    def _frames(self) -> list[tuple[str, int]]:
        out = []
        for k, (kp, i) in enumerate(zip(self.spec.keypoints, self.hand.keypoint_ids)):
            site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, f"{SURFACE_SITE_PREFIX}{k}")
            out.append(("site", site) if site >= 0 else (kp.type, int(i)))
        return out

    def _add_surface_sites(self, mj: mujoco.MjSpec) -> None:
        model = mj.compile()
        hand = HandModel(self.spec, model)
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        frames = [(kp.type, int(i)) for kp, i in zip(self.spec.keypoints, hand.keypoint_ids)]
        points = tip_surface_points(model, data, frames)
        for k, ((kind, i), kp, point) in enumerate(zip(frames, self.spec.keypoints, points)):
            if kp.human not in TIPS or point is None:
                continue
            body = model.site_bodyid[i] if kind == "site" else i
            local = data.xmat[body].reshape(3, 3).T @ (point - data.xpos[body])
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)
            mj.body(name).add_site(name=f"{SURFACE_SITE_PREFIX}{k}", pos=local.tolist(), size=[0.002, 0, 0], group=4)

    def _fingers(self) -> list[tuple[np.ndarray, np.ndarray, tuple[int, ...]]]:
        """Per finger with keypoints: (qpos addresses of its hand joints, its keypoint rows, its collision geoms)."""
        model, out = self.model, []
        frame_body = [model.site_bodyid[i] if kind == "site" else i for kind, i in self.frames]
        hand_adr = set(self.hand.qpos_adr.tolist())
        for bodies in self.groups.finger_bodies.values():
            adr = [int(model.jnt_qposadr[j]) for j in range(model.njnt) if model.jnt_bodyid[j] in bodies
                   and int(model.jnt_qposadr[j]) in hand_adr]
            rows = [r for r, b in enumerate(frame_body) if b in bodies]
            geoms = tuple(g for group in self.groups.fingers.values() for g in group if model.geom_bodyid[g] in bodies)
            if adr and rows:  # (a subtree split into collision groups where it branches: all of its groups' geoms)
                out.append((np.array(adr), np.array(rows), geoms))
        return out

    def _object_bodies(self) -> set[int]:
        """The mocap bodies of the object and of the fixtures: not part of the hand."""
        return {int(np.nonzero(self.model.body_mocapid == m)[0][0]) for m in (self.object_mocap, self.fixture_mocap)
                if m >= 0}

    def _mocap_geoms(self, mocap: int) -> list[int]:
        if mocap < 0:
            return []
        body = int(np.nonzero(self.model.body_mocapid == mocap)[0][0])
        return [g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] == body]

    @property
    def passing_links(self) -> dict[str, np.ndarray]:
        """finger -> the collision geoms of its last link (the moving link its tip frame is welded to, and what hangs
        below it), which may enter the object while the finger is on its contact target; empty without contact
        targets."""
        return dict(self._last_links)

    def _finger_last_links(self) -> dict[str, np.ndarray]:
        out = {}
        for row, _, finger in self._contact_rows:
            kind, i = self.frames[row]
            out[finger] = link_geoms(self.model, int(self.model.site_bodyid[i] if kind == "site" else i))
        return out

    def _collision_limit(self) -> ContactAvoidanceLimit | None:
        object_geoms, fixture_geoms = self._mocap_geoms(self.object_mocap), self._mocap_geoms(self.fixture_mocap)
        self._object_geoms = np.array(object_geoms, int)
        return avoidance_limit(self.model, self.groups, self.options, self.q_rest, object_geoms=object_geoms,
                               fixture_geoms=fixture_geoms, name=self.spec.file.name)

    # -- state --
    def reset(self, q: np.ndarray | None = None) -> None:
        """Back to the rest pose (or ``q`` (dof,)); the next step is a cold start."""
        qpos = self.q_rest.copy()
        if q is not None:
            qpos[self.hand.qpos_adr] = np.clip(q, self.hand.lower, self.hand.upper)
        self._couple(qpos)
        self.configuration.update(qpos)
        self._cold = True
        self._pressed = False
        self._lm = self.options.damping
        self._q_base_prev: np.ndarray | None = None
        self._targets = self.keypoint_positions()

    def base_pose_of(self, q_base: np.ndarray) -> np.ndarray:
        """(7,) the world pose of the base body [x y z qw qx qy qz] at floating-base joints ``q_base`` (6,), the
        hand joints aside (what `step` reports as ``base_pose`` for its ``q_base``)."""
        return matrix_to_pose(root_pose_from_base_joints(np.asarray(q_base, float), self.T_root0) @ self.T_root_base)

    def cold_start(self) -> None:
        """Solve the next frame as a cold start (each finger from the nearest seed of `seeds`, or where it is)."""
        self._cold = True

    @property
    def dof(self) -> int:
        return self.hand.dof

    def keypoint_positions(self) -> np.ndarray:
        """(n, 3) [m] IK-world positions of the controlled keypoint frames now, in hand-file order."""
        data = self.configuration.data
        return np.array([data.site_xpos[i] if kind == "site" else data.xpos[i] for kind, i in self.frames])

    # -- targets --
    def targets_operator(self, keypoints_wrist: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
        """(n, 3) [m] robot targets in the operator frame: declared keypoints scaled about the wrist, with the
        pinch projection; and the pinch blend per finger."""
        opt = self.options
        kp = np.asarray(keypoints_wrist, float)
        targets = kp[self.human_index] * opt.scale
        pinch: dict[str, float] = {}
        rows = self._rows_of_human
        if opt.pinch and THUMB_TIP in rows and self._pinch_tips:
            dv = kp[self._pinch_tips] - kp[THUMB_TIP]  # all fingertips at once: most frames pinch none
            dv *= dv
            near = np.nonzero(dv[:, 0] + dv[:, 1] + dv[:, 2] < opt.pinch_open_m ** 2)[0]
            thumb = rows[THUMB_TIP]
            thumb_shift, total = np.zeros(3), 0.0
            for human in (self._pinch_tips[i] for i in near):
                finger = FINGER_TIPS[human]
                dv = kp[human] - kp[THUMB_TIP]
                d = math.sqrt(float(dv @ dv))
                w = min(1.0, max(0.0, (opt.pinch_open_m - d) / (opt.pinch_open_m - opt.pinch_close_m)))
                if w <= 0:
                    continue
                r = rows[human]
                a, b = targets[thumb], targets[r]
                gap = b - a
                n = math.sqrt(float(gap @ gap))
                u = gap / n if n > 1e-9 else np.zeros(3)
                mid = 0.5 * (a + b)
                targets[r] = (1 - w) * b + w * (mid + 0.5 * opt.pinch_gap_m * u)
                thumb_shift += w * (mid - 0.5 * opt.pinch_gap_m * u - a)
                total += w
                pinch[finger] = w
            if total > 0:
                targets[thumb] = targets[thumb] + thumb_shift / max(1.0, total)
        return targets, pinch

    # -- solve --
    def step(self, keypoints_wrist: np.ndarray, wrist_pose: np.ndarray | None = None,
             object_pose: np.ndarray | None = None, *, iterations: int | None = None) -> StepResult:
        """Solve one frame. ``keypoints_wrist`` (21, 3) [m] in the operator frame; ``wrist_pose`` (7,) T_world_wrist
        (required with a free wrist; with a fixed wrist it only places the object); ``object_pose`` (7,) T_world_obj
        (needs the obstacle given at construction; with a fixed wrist and no ``wrist_pose`` it is taken in the
        operator frame)."""
        t0 = time.perf_counter()
        opt = self.options
        targets_op, pinch = self.targets_operator(keypoints_wrist)
        if self.free and wrist_pose is None:
            raise T2RError("a free-wrist retargeter needs the wrist pose T_world_wrist with every frame")
        T_ik_wrist = pose_to_matrix(wrist_pose) if self.floating else self.T_ik_wrist0
        targets = targets_op @ T_ik_wrist[:3, :3].T + T_ik_wrist[:3, 3]
        T_obj = None
        if self.object_mocap >= 0 and object_pose is not None:
            T_obj = pose_to_matrix(object_pose)
            if not self.floating:
                T_world_wrist = pose_to_matrix(wrist_pose) if wrist_pose is not None else np.eye(4)
                T_obj = self.T_ik_wrist0 @ invert(T_world_wrist) @ T_obj
        contact: dict[str, float] = {}
        if self.surface is not None and T_obj is not None:
            contact = self._contact_targets(targets, np.asarray(keypoints_wrist, float), T_ik_wrist, T_obj)
        if self._last_links and self.collision is not None:  # a fingertip on its contact target may enter the object
            for finger, geoms in self._last_links.items():
                self.collision.set_passing(geoms, self._object_geoms, contact.get(finger, 0.0) > 0)
        T_ik_world = self._ik_from_world(wrist_pose) if self.fixtures is not None else None
        if T_ik_world is not None and len(self._tip_rows):  # fingertip targets out of the fixtures' clearance
            T_world_ik = invert(T_ik_world)
            tips = targets[self._tip_rows] @ T_world_ik[:3, :3].T + T_world_ik[:3, 3]
            wrist = T_world_ik[:3, :3] @ T_ik_wrist[:3, 3] + T_world_ik[:3, 3]
            targets[self._tip_rows] = self.fixtures.push_out(tips, wrist) @ T_ik_world[:3, :3].T + T_ik_world[:3, 3]
        for task in self.keypoint_tasks:
            if isinstance(task, KeypointTask):
                task.set_targets(targets)
        self._targets = targets
        data = self.configuration.data
        if self.floating:
            T_world_base = T_ik_wrist @ self.T_wrist_base
            self.base_task.set_target(mink.SE3.from_matrix(T_world_base))
            q_base = base_joints_from_pose(T_world_base @ invert(self.T_root_base), self.T_root0, self._q_base_prev)
            data.qpos[self.base_qpos_adr] = q_base  # analytic warm start of the base; the IK refines it
        if self.object_mocap >= 0:
            if T_obj is None:
                data.mocap_pos[self.object_mocap] = [1e3, 1e3, 1e3]  # no pose this frame: out of the way
            else:
                pose = matrix_to_pose(T_obj)
                data.mocap_pos[self.object_mocap] = pose[:3]
                data.mocap_quat[self.object_mocap] = pose[3:]
        if self.fixture_mocap >= 0:  # the fixtures stand in the world (out of the way when it cannot be placed)
            pose = np.r_[1e3, 1e3, 1e3, 1.0, 0, 0, 0] if T_ik_world is None else matrix_to_pose(T_ik_world)
            data.mocap_pos[self.fixture_mocap], data.mocap_quat[self.fixture_mocap] = pose[:3], pose[3:]
        if self.floating or self.object_mocap >= 0 or self.fixture_mocap >= 0:
            self.configuration.update()
        self._aim_frame_tasks()
        if self._cold and iterations is None:
            done = self._cold_solve(targets)
        else:
            done = self._iterate(iterations or opt.iterations)
            if self._pressed and self._penetration() > PENETRATION_TOLERANCE:
                # the linearised rows let a pair in (thin plates, fast frames): push it out with fresh rows and
                # short steps, over which the rows stay accurate
                step, self._max_step = self._max_step, self._max_step * FIX_STEP_FRACTION
                try:
                    done += self._iterate(opt.iterations, redetect=True)
                finally:
                    self._max_step = step
        self._cold = False
        # the QP's bounds keep the joints inside their limits; clip against rounding, and say so if it mattered
        hand_q = data.qpos[self.hand.qpos_adr]
        q = np.minimum(np.maximum(hand_q, self.hand.lower), self.hand.upper)  # np.clip, without its overhead
        clipped = bool((q != hand_q).any())
        data.qpos[self.hand.qpos_adr] = q
        self._couple(data.qpos)  # mimic joints follow a clipped leader
        q_base = base_pose = None
        if self.floating:
            base_q = data.qpos[self.base_qpos_adr]
            q_base = np.minimum(np.maximum(base_q, self._base_lo), self._base_hi)
            clipped |= bool((q_base != base_q).any())
            data.qpos[self.base_qpos_adr] = q_base
            self._q_base_prev = q_base
        elif self.free:  # a rigid wrist: the base is the wrist through the mount, its joints in closed form
            T_world_root = pose_to_matrix(wrist_pose) @ self.T_wrist_base @ invert(self.T_root_base)
            q_base = np.clip(base_joints_from_pose(T_world_root, self.T_root0, self._q_base_prev),
                             self._base_lo, self._base_hi)
            self._q_base_prev = q_base
            base_pose = matrix_to_pose(root_pose_from_base_joints(q_base, self.T_root0) @ self.T_root_base)
        if clipped or done == 0 or self._keypoint_error is None:
            self.configuration.update()
            err = np.linalg.norm(self.keypoint_positions() - targets, axis=1)
        else:
            sq = self._keypoint_error * self._keypoint_error
            err = np.sqrt(sq[:, 0] + sq[:, 1] + sq[:, 2])
        if self.floating:
            base_pose = matrix_to_pose(body_matrix(data, self.hand.base_body_id))
        error = float(err[self._error_rows].max()) if len(self._error_rows) else 0.0
        rows = self.collision_rows
        return StepResult(q=q.copy(), q_base=q_base, base_pose=base_pose, iterations=done, error_m=error,
                          ik_ms=1e3 * (time.perf_counter() - t0), collision_rows=rows, pinch=pinch, contact=contact)

    def _ik_from_world(self, wrist_pose: np.ndarray | None) -> np.ndarray | None:
        """T_ik_world: the identity with a floating base; with the base fixed in the IK, through the wrist (None
        without its pose)."""
        if self.floating:
            return np.eye(4)
        return None if wrist_pose is None else self.T_ik_wrist0 @ invert(pose_to_matrix(wrist_pose))

    def base_output(self, base_pose: np.ndarray, previous: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(q_base (6,), base_pose (7,)) of a free wrist's base body at world pose ``base_pose``: the floating-base
        joints (inside their ranges, angles unwrapped towards ``previous``) and the pose they give."""
        T_world_root = pose_to_matrix(base_pose) @ invert(self.T_root_base)
        q_base = np.clip(base_joints_from_pose(T_world_root, self.T_root0, previous), self._base_lo, self._base_hi)
        return q_base, matrix_to_pose(root_pose_from_base_joints(q_base, self.T_root0) @ self.T_root_base)

    def _contact_targets(self, targets: np.ndarray, keypoints_wrist: np.ndarray, T_ik_wrist: np.ndarray,
                         T_obj: np.ndarray) -> dict[str, float]:
        """Blend the fingertip rows of ``targets`` (IK world, in place) towards their contact targets; the blend
        per finger that has one (see `RetargetOptions.contact_targets`)."""
        opt = self.options
        T_obj_inv = invert(T_obj)
        A = T_obj_inv @ T_ik_wrist  # operator frame -> object frame
        blend: dict[str, float] = {}
        for row, human, finger in self._contact_rows:
            tip = A[:3, :3] @ keypoints_wrist[human] + A[:3, 3]  # the human's own tip, unscaled, object frame
            hit = self.surface.nearest(tip, opt.contact_open_m)
            if hit is None:
                continue
            point, distance, normal = hit
            w = min(1.0, max(0.0, (opt.contact_open_m - distance) / (opt.contact_open_m - opt.contact_close_m)))
            if w <= 0:
                continue
            goal = T_obj[:3, :3] @ (point - opt.contact_squeeze_m * normal) + T_obj[:3, 3]
            targets[row] = (1 - w) * targets[row] + w * goal
            blend[finger] = w
        return blend

    def _base_dofs(self) -> np.ndarray:
        return np.array([self.model.jnt_dofadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                         for n in BASE_JOINTS])

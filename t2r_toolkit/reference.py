"""The kinematic reference (paper §III-A): human hand keypoints -> robot joint targets ``q_ref`` by mink IK.

Works for any hand file, driven only by its declarations: one position target per declared keypoint
correspondence (weighted), the wrist as a 6-DoF task on the floating base through the hand's mount,
a posture task, joint limits, and velocity-damper limits that keep different fingers (and fingers and
palm, and the hand and an optional object) apart. Every frame is warm-started from the last solution.

Frames (see ``docs/retargeting.md``)::

    human keypoints  p_k       (21, 3) [m] in the operator (wrist) frame
    hand file mount  T_wrist_base          pose of the base body in the operator frame
    fixed wrist      target_k = T_ik_base0 · inv(T_wrist_base) · (s p_k)     (the IK world is the hand's)
    free wrist       target_k = T_world_wrist · (s p_k);  base task: T_world_wrist · T_wrist_base

    ref = KinematicReference(get_plugins().hands.get("leap"), RetargetOptions(wrist="fixed"))
    step = ref.step(keypoints_wrist)          # StepResult: q (dof,), iterations, error_m, ...
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import daqp
import mink
import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.model import BASE_JOINTS, HandModel, hand_mjspec
from t2r_toolkit.hands.spec import HandSpec

log = logging.getLogger(__name__)

THUMB_TIP = 4
FINGER_TIPS = {8: "index", 12: "middle", 16: "ring", 20: "little"}
TIPS = (THUMB_TIP, *FINGER_TIPS)
"""MANO indices of the five fingertips."""
SURFACE_SITE_PREFIX = "t2r_surface_"
OBJECT_BODY = "t2r_object"
REDETECT_STEP = 0.08
"""[rad] after the joints moved this far within a frame the collision rows are found anew, not re-linearised."""
PENETRATION_TOLERANCE = 2e-4
"""[m] a frame that ends deeper than this in a pair it avoids gets more iterations with fresh collision rows."""
FIX_STEP_FRACTION = 0.2
"""Step bound of those iterations, as a fraction of ``max_step``."""
COLD_PENETRATION_M = 5e-4
"""A cold-start solution penetrating deeper than this [m] is not used when a collision-free seed exists."""
LM_DAMPING_MAX = 10.0
"""Ceiling of the adaptive Levenberg-Marquardt damping (the task costs are in hand lengths and radians)."""
PALM_BIT, OBJECT_BIT = 1 << 0, 1 << 30
"""Contact bits of the IK model: palm, object; finger i gets bit 1 << (i + 1)."""


class OptionsError(T2RError):
    """A retargeting option is out of range."""


@dataclass(frozen=True, kw_only=True)
class RetargetOptions:
    """How the kinematic reference maps human motion to a robot hand (keyword-only; None = the hand file's)."""

    scale: float | None = None
    """Human keypoint vectors (about the wrist) are multiplied by this; None: the hand file's ``retarget.scale``."""
    lowpass_cutoff_hz: float | None = None
    """First-order low-pass on the targets (keypoints and wrist pose) [Hz]; None: the hand file's; 0: off."""
    posture_cost: float | None = None
    """Weight of the posture task (pulls towards the rest pose) relative to a keypoint of weight 1 whose error is
    measured in hand lengths; None: the hand file's ``retarget.posture_cost``."""
    wrist: Literal["free", "fixed"] = "free"
    """free: the floating base follows T_world_wrist · T_wrist_base; fixed: fingers only, in the base frame."""
    keypoints: Literal["all", "tips"] = "all"
    """all: every correspondence of the hand file; tips: its fingertips only (as the peers' vector retargeting: the
    fingers' shape is then free, which reaches out-of-scale targets better)."""
    tip_offset: Literal["origin", "surface"] = "origin"
    """origin: fingertip keypoints drive the declared frames; surface: the point of the tip's collision surface
    furthest along the finger (the human tip keypoint lies on the skin)."""
    pinch: bool = True
    """DexPilot-style pinch projection: close the thumb and a fingertip when the human pinches."""
    pinch_close_m: float = 0.03
    """Human thumb-to-fingertip distance [m] at and below which the robot tips are brought together."""
    pinch_open_m: float = 0.05
    """Distance [m] at and above which the targets are the plain scaled keypoints (linear blend between)."""
    pinch_gap_m: float = 0.0
    """Distance [m] left between the two tip targets of a full pinch (collision avoidance keeps the pads apart)."""
    collision: bool = True
    """Keep different fingers, and fingers and palm, apart (velocity-damper limits on the collision geoms)."""
    collision_min_distance_m: float = 0.002
    collision_detection_m: float = 0.01
    """Geom pairs closer than this [m] get a limit row."""
    collision_gain: float = 0.85
    """Fraction (0, 1] of the remaining distance a pair may close per iteration."""
    object_min_distance_m: float = 0.001
    contact_targets: bool = False
    """Object-aware fingertips (needs the object: ``obstacle`` and its pose every frame): a fingertip the human
    holds within ``contact_open_m`` of the object's surface is drawn to the surface point nearest the human's own
    (unscaled) tip, ``contact_squeeze_m`` inside it. The plain targets scale the human's grasp about the wrist, so
    on a hand larger than the human's they open the grasp by the scale (the human's 6.5-8 cm between thumb and
    index keypoints on a 6 cm cube become 8-10 cm at scale 1.25) and a position-controlled hand never presses.
    The fingers then do not avoid the object (the palm still does). Needs ``tip_offset='surface'``; the
    object-aware reference is `OBJECT_AWARE`."""
    contact_close_m: float = 0.015
    """Human tip to object surface distance [m] at and below which the tip target is the contact target."""
    contact_open_m: float = 0.03
    """Distance [m] at and above which the tip target is the plain one (linear blend between)."""
    contact_squeeze_m: float = 0.01
    """Depth [m] of the contact target inside the object: a PD-controlled finger presses with about its joint
    stiffness times the angle this depth takes (LEAP: ~0.3 N at the tip per millimetre)."""
    iterations: int = 3
    """Most solver iterations per frame (warm-started); fewer once the keypoints are within ``tolerance_m``, the
    objective gains less than ``converged`` or a step is below ``step_tolerance``."""
    first_iterations: int = 100
    """Iterations per seed of a cold start (the first frame, and after a reset or re-acquisition)."""
    cold_tolerance_m: float = 5e-4
    """A cold start stops trying seeds once every finger's keypoints are this close [m]."""
    cold_seeds: int = 8
    """A cold start solves from this many seeds (rest, mid-range, then random) and keeps, finger by finger, the best:
    joint limits give single-seed IK local minima on strongly flexed fingers."""
    step_tolerance: float = 2e-4
    """[rad] stop iterating a frame once the largest joint step is below this."""
    tolerance_m: float = 2.5e-4
    """[m] stop iterating a frame once every weighted keypoint is this close to its target."""
    converged: float = 1e-3
    """Stop iterating a frame once an iteration lowers the objective by less than this fraction (a compromise
    between unreachable targets has been found)."""
    max_step: float = 0.15
    """[rad] (or [m] for slides) largest joint step of one iteration: keeps the collision rows' linearisation valid
    (a finger moves at most about a centimetre per iteration) and cold starts from tunnelling through fingers."""
    damping: float = 1e-4
    """Levenberg-Marquardt damping on every joint step."""
    lm_damping: float = 0.1
    """Error-scaled damping of the keypoint tasks (steadies unreachable targets)."""
    limit_gain: float = 0.95
    wrist_cost: float = 30.0
    """Weight of the base (wrist) task relative to a keypoint of weight 1 (free wrist): the floating base moves off
    the wrist only a little, to help fingers that cannot reach. ``math.inf``: the base is exactly
    T_world_wrist · T_wrist_base and the fingers are solved in its frame (no floating base in the IK; faster)."""
    jump_m: float = 0.06
    """A keypoint moving more than this [m] from the last accepted frame is a jump: the output is held."""
    wrist_jump_m: float = 0.15
    """The same for the wrist position [m] (free wrist)."""
    max_held: int = 15
    """After this many consecutive held frames: a jump is accepted as a re-acquisition; missing keypoints
    mark the frames rejected (the output stays held)."""
    fused_tasks: bool = True
    """One mink task for all keypoints (same QP as one FrameTask each, several times faster)."""

    def __post_init__(self) -> None:
        positive = ("pinch_close_m", "pinch_open_m", "contact_close_m", "contact_open_m", "collision_detection_m",
                    "collision_gain", "jump_m", "wrist_jump_m", "step_tolerance", "limit_gain", "max_step",
                    "tolerance_m", "converged")
        for name in positive:
            if not getattr(self, name) > 0:
                raise OptionsError(f"retarget option {name} must be > 0, got {getattr(self, name)!r}")
        for name in ("damping", "lm_damping", "wrist_cost", "pinch_gap_m", "collision_min_distance_m",
                     "object_min_distance_m", "contact_squeeze_m"):
            if not getattr(self, name) >= 0:
                raise OptionsError(f"retarget option {name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("scale", "posture_cost"):
            value = getattr(self, name)
            if value is not None and not value > 0 and not (name == "posture_cost" and value == 0):
                raise OptionsError(f"retarget option {name} must be > 0, got {value!r}")
        if self.lowpass_cutoff_hz is not None and not self.lowpass_cutoff_hz >= 0:
            raise OptionsError(f"retarget option lowpass_cutoff_hz must be >= 0 (0 = off), got {self.lowpass_cutoff_hz!r}")
        if self.pinch_open_m <= self.pinch_close_m:
            raise OptionsError(f"pinch_open_m ({self.pinch_open_m}) must exceed pinch_close_m ({self.pinch_close_m})")
        if self.contact_open_m <= self.contact_close_m:
            raise OptionsError(f"contact_open_m ({self.contact_open_m}) must exceed contact_close_m "
                               f"({self.contact_close_m})")
        if self.contact_targets and self.tip_offset != "surface":
            raise OptionsError("contact_targets put the fingertips' surface on the object: set tip_offset='surface'")
        if self.collision_gain > 1 or self.limit_gain > 1:
            raise OptionsError("collision_gain and limit_gain must be in (0, 1]")
        for name, valid in (("wrist", ("free", "fixed")), ("tip_offset", ("origin", "surface")),
                            ("keypoints", ("all", "tips"))):
            if getattr(self, name) not in valid:
                raise OptionsError(f"retarget option {name} must be one of {', '.join(valid)}, got {getattr(self, name)!r}")
        if min(self.iterations, self.first_iterations, self.max_held, self.cold_seeds) < 1:
            raise OptionsError("iterations, first_iterations, cold_seeds and max_held must be >= 1")

    def resolved(self, spec: HandSpec) -> RetargetOptions:
        """These options with every None replaced by the hand file's ``[retarget]`` default."""
        cutoff = self.lowpass_cutoff_hz
        if cutoff is None:
            cutoff = spec.retarget.lowpass_cutoff_hz or 0.0
        return replace(self, scale=self.scale or spec.retarget.scale, lowpass_cutoff_hz=cutoff,
                       posture_cost=spec.retarget.posture_cost if self.posture_cost is None else self.posture_cost)


OBJECT_AWARE = RetargetOptions(tip_offset="surface", contact_targets=True)
"""The object-aware kinematic reference (``kinematic:contact`` in `t2r eval` and `t2r collect`, the teachers'
default): fingertips the human holds on the object are put on it."""


# -- small transforms (4x4 matrices, poses [x y z qw qx qy qz]) ------------------------------------
def pose_to_matrix(pose) -> np.ndarray:
    pose = np.asarray(pose, float)
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, pose[3:7] / np.linalg.norm(pose[3:7]))
    T = np.eye(4)
    T[:3, :3] = mat.reshape(3, 3)
    T[:3, 3] = pose[:3]
    return T


def matrix_to_pose(T: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).reshape(9))
    return np.concatenate([T[:3, 3], quat])


def invert(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _body_matrix(data: mujoco.MjData, body: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.xmat[body].reshape(3, 3)
    T[:3, 3] = data.xpos[body]
    return T


def base_joints_from_pose(T_parent_root: np.ndarray, T_root0: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """The 6 floating-base joints (slides x y z, then hinges about x, y, z: intrinsic XYZ) that put the root body at
    ``T_parent_root`` when its rest pose in the parent is ``T_root0``. Angles are unwrapped towards ``previous``."""
    T = invert(T_root0) @ T_parent_root
    R = T[:3, :3]
    b = math.asin(max(-1.0, min(1.0, R[0, 2])))
    a = math.atan2(-R[1, 2], R[2, 2])
    c = math.atan2(-R[0, 1], R[0, 0])
    angles = np.array([a, b, c])
    if previous is not None:
        for i in (0, 2):  # the middle angle of XYZ Euler angles stays in [-pi/2, pi/2]
            angles[i] += 2 * np.pi * np.round((previous[3 + i] - angles[i]) / (2 * np.pi))
            angles[i] = float(np.clip(angles[i], -2 * np.pi, 2 * np.pi))
    return np.concatenate([T[:3, 3], angles])


def root_pose_from_base_joints(q_base: np.ndarray, T_root0: np.ndarray) -> np.ndarray:
    """T_parent_root (4, 4) of the floating base joints ``q_base`` (6,): the inverse of `base_joints_from_pose`."""
    a, b, c = q_base[3:]
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    Rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    Ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    Rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = Rx @ Ry @ Rz
    T[:3, 3] = q_base[:3]
    return T_root0 @ T


# -- mink pieces --------------------------------------------------------------------------------------
_FRICTIONLESS = int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS)
"""As a plain int: comparing an array with the enum converts element by element (~30 us a call)."""
_UNBOUNDED_BELOW = np.full(256, -1e30)
"""Lower bounds of the collision rows (one-sided), sliced instead of allocated per QP."""


class KeypointTask(mink.Task):
    """Position targets for n frames in one task (k = 3n): the same QP terms as n mink `FrameTask`s with
    ``orientation_cost=0`` and these position costs (the error is taken in the world frame instead of each
    frame's own, which the isotropic cost makes equivalent), assembled in one pass."""

    def __init__(self, model: mujoco.MjModel, frames: list[tuple[str, int]], costs: np.ndarray, lm_damping: float = 0.0):
        self.k = 3 * len(frames)
        super().__init__(cost=np.repeat(np.asarray(costs, float), 3), gain=1.0, lm_damping=lm_damping)
        self.model = model
        self.frames = list(frames)
        self._sites = np.array([i for kind, i in frames if kind == "site"], int)
        self._bodies = np.array([i for kind, i in frames if kind == "body"], int)
        self._site_rows = np.array([r for r, (kind, _) in enumerate(frames) if kind == "site"], int)
        self._body_rows = np.array([r for r, (kind, _) in enumerate(frames) if kind == "body"], int)
        self.targets = np.zeros((len(frames), 3))
        self._jac = np.zeros((self.k, model.nv))

    def set_targets(self, targets: np.ndarray) -> None:
        """World positions (n, 3) [m] for the frames, in task order."""
        self.targets = np.array(targets, float).reshape(-1, 3)

    def positions(self, data: mujoco.MjData) -> np.ndarray:
        out = np.empty((len(self.frames), 3))
        out[self._site_rows] = data.site_xpos[self._sites]
        out[self._body_rows] = data.xpos[self._bodies]
        return out

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return (self.positions(configuration.data) - self.targets).reshape(-1)

    def compute_qp_residual(self, configuration: mink.Configuration) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's weighted residual (``Task._weighted_residual`` with gain 1), error and Jacobian in one pass."""
        weighted_error, mu = self.compute_qp_error(configuration)
        return self.weighted_jacobian(configuration), weighted_error, mu

    def compute_qp_error(self, configuration: mink.Configuration) -> tuple[np.ndarray, float]:
        """The weighted error and LM term of `compute_qp_residual` alone (a trial step needs only its cost)."""
        self.last_error = (self.positions(configuration.data) - self.targets).reshape(-1)
        weighted_error = -self.cost * self.last_error
        return weighted_error, self.lm_damping * float(weighted_error @ weighted_error)

    def weighted_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return self.cost[:, None] * self.compute_jacobian(configuration)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        model, data, jac = self.model, configuration.data, self._jac
        for row, (kind, i) in enumerate(self.frames):
            if kind == "site":
                mujoco.mj_jacSite(model, data, jac[3 * row:3 * row + 3], None, i)
            else:
                mujoco.mj_jacBody(model, data, jac[3 * row:3 * row + 3], None, i)
        return jac


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (m, 3) arrays (np.cross costs ~20 us of overhead per call)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


class ContactAvoidanceLimit(mink.Limit):
    """mink's collision-avoidance velocity damper (``CollisionAvoidanceLimit``) with MuJoCo's own collision pipeline
    as the distance query: one ``mj_collision`` over geoms whose contact bits select the pairs (different fingers,
    finger and palm, hand and object) and whose margins are half the detection distance, instead of one
    ``mj_geomDistance`` per listed pair. The contacts are frictionless (condim 1), so ``mj_makeConstraint`` writes
    each one's d(dist)/dq as a dense constraint row in C; `rows` computes the same from ``cdof`` (for sparse
    models, and as its check). One row per contact (a box pair may give several):
    ``-dd/dq · dq <= gain · (dist - min_dist)`` while apart, ``<= 0`` (no closer) inside ``min_dist``, and a push
    back to contact when penetrating. Pairs that touch in the rest pose are ignored."""

    def __init__(self, model: mujoco.MjModel, *, gain: float, detection: float, min_distance: np.ndarray,
                 ignore: set[tuple[int, int]] = frozenset()):
        self.model = model
        self.gain = gain
        self.detection = detection
        self.min_distance = np.asarray(min_distance, float)
        """(ngeom,) [m]: a pair keeps the larger of its two geoms' values."""
        self.ignore_keys = np.array(sorted(a * model.ngeom + b for a, b in ignore), int)
        self._ignored = np.zeros((model.ngeom, model.ngeom), bool)
        """ignored[a, b]: the pair is ignored (both orders; a table lookup, np.isin costs ~20 us a call)."""
        for a, b in ignore:
            self._ignored[a, b] = self._ignored[b, a] = True
        self.last_rows = 0
        self.last_dist = np.zeros(0)
        self._none = (np.zeros((0, 2), int), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
        self._dmin = float(self.min_distance[0]) if np.all(self.min_distance == self.min_distance[0]) else None
        self._native = bool(np.all(model.geom_condim[model.geom_contype > 0] == 1)) and not mujoco.mj_isSparse(model)
        """Rows from mj_makeConstraint (the IK model's contacts are frictionless and its Jacobians dense)."""
        self.penetrating = False
        """Whether the last call found a penetrating pair (its row pushes the pair apart)."""
        # chain[b, v]: dof v moves body b (the dofs of b and its ancestors)
        self._chain = np.zeros((model.nbody, model.nv), bool)
        for b in range(1, model.nbody):
            a = b
            while a > 0:
                start, num = model.body_dofadr[a], model.body_dofnum[a]
                if num:
                    self._chain[b, start:start + num] = True
                a = model.body_parentid[a]

    def contacts(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The selected contacts within the detection distance: geom ids (m, 2), dist (m,), midpoints (m, 3),
        normals (m, 3) (from the first geom to the second). A box pair may give several (one per corner/edge)."""
        mujoco.mj_collision(self.model, data)
        if data.ncon == 0:
            return self._none
        con = data.contact
        geom, dist, pos, normal = con.geom, con.dist, con.pos, con.frame[:, :3]
        if len(self.ignore_keys):
            keep = ~self._ignored[geom[:, 0], geom[:, 1]]
            geom, dist, pos, normal = geom[keep], dist[keep], pos[keep], normal[keep]
        return geom, dist, pos, normal

    def rows(self, data: mujoco.MjData, geoms: np.ndarray, dist: np.ndarray, mid: np.ndarray,
             normal: np.ndarray) -> np.ndarray:
        """(m, nv): d(dist)/dq of each contact (the normal component of the relative velocity of its two points)."""
        model = self.model
        m = len(dist)
        bodies = model.geom_bodyid[geoms.T.reshape(-1)]  # first geoms, then second geoms
        half = 0.5 * dist[:, None] * normal
        points = np.concatenate([mid - half, mid + half])
        normals = np.concatenate([normal, normal])
        off = points - data.subtree_com[model.body_rootid[bodies]]
        cdof = data.cdof
        r = normals @ cdof[:, 3:].T + _cross(off, normals) @ cdof[:, :3].T
        r *= self._chain[bodies]
        return r[m:] - r[:m]

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.limits.Constraint:
        data, model = configuration.data, self.model
        if self._native:
            # condim-1 contacts: mj_makeConstraint writes exactly these rows (d(dist)/dq) as dense efc_J, in C
            mujoco.mj_collision(model, data)
            mujoco.mj_makeConstraint(model, data)
            nefc = data.nefc
            if nefc == data.ncon:  # the usual case: one row per contact, in contact order, nothing else
                geoms, dist = data.contact.geom, data.efc_pos[:nefc].copy()  # kept past the next query
                J = data.efc_J[:nefc * model.nv].reshape(nefc, model.nv)
            else:
                sel = np.nonzero(data.efc_type[:nefc] == _FRICTIONLESS)[0]
                geoms = data.contact.geom[data.efc_id[sel]] if len(sel) else self._none[0]
                dist = data.efc_pos[sel]
                J = data.efc_J.reshape(nefc, model.nv)[sel] if len(sel) else np.zeros((0, model.nv))
            if len(self.ignore_keys) and len(dist):
                keep = ~self._ignored[geoms[:, 0], geoms[:, 1]]
                geoms, dist, J = geoms[keep], dist[keep], J[keep]
        else:
            geoms, dist, mid, normal = self.contacts(data)
            J = self.rows(data, geoms, dist, mid, normal) if len(dist) else None
        self.last_rows = len(dist)
        self.last_dist = dist
        self.penetrating = bool(np.any(dist < 0))
        if not len(dist):
            return mink.limits.Constraint()
        G = -J
        dmin = self._dmin if self._dmin is not None else \
            np.maximum(self.min_distance[geoms[:, 0]], self.min_distance[geoms[:, 1]])
        h = np.where(dist > dmin, self.gain * (dist - dmin), np.where(dist < 0, self.gain * dist, 0.0)) / dt
        return mink.limits.Constraint(G=G, h=h)


# -- the hand's collision groups, derived from the kinematic tree ---------------------------------------
@dataclass(frozen=True)
class CollisionGroups:
    """Collision geoms of a compiled hand grouped from its tree: the palm (the base body's weld) and one group per
    finger (each jointed subtree hanging off the palm), named by its first body."""

    palm: tuple[int, ...]
    fingers: dict[str, tuple[int, ...]]
    finger_roots: dict[str, tuple[int, ...]]
    """Geoms welded to each finger's first body (in contact with the palm by design: not a palm pair)."""
    finger_bodies: dict[str, tuple[int, ...]]

    def pairs(self, kind: Literal["finger-finger", "finger-palm", "all"] = "all") -> np.ndarray:
        """(P, 2) geom-id pairs: different fingers, and/or finger (beyond its first link) and palm."""
        out: list[tuple[int, int]] = []
        names = list(self.fingers)
        if kind in ("finger-finger", "all"):
            for i, a in enumerate(names):
                for b in names[i + 1:]:
                    out += [(min(g, h), max(g, h)) for g in self.fingers[a] for h in self.fingers[b]]
        if kind in ("finger-palm", "all"):
            for name, geoms in self.fingers.items():
                root = set(self.finger_roots[name])
                out += [(min(g, h), max(g, h)) for g in geoms if g not in root for h in self.palm]
        return np.array(sorted(set(out)), int).reshape(-1, 2)


def _refresh_body_collision(model: mujoco.MjModel) -> None:
    """Recompute the per-body fields the compiler derives from the geoms (the broadphase filters body pairs with
    them): after changing geom contact bits or margins on a compiled model, MuJoCo would otherwise miss pairs
    within the new margins."""
    for b in range(model.nbody):
        geoms = np.nonzero(model.geom_bodyid == b)[0]
        model.body_contype[b] = np.bitwise_or.reduce(model.geom_contype[geoms]) if len(geoms) else 0
        model.body_conaffinity[b] = np.bitwise_or.reduce(model.geom_conaffinity[geoms]) if len(geoms) else 0
        model.body_margin[b] = model.geom_margin[geoms].max() if len(geoms) else 0.0


def _is_collision_geom(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


def collision_groups(model: mujoco.MjModel, base_body: int, *, skip_bodies: set[int] = frozenset()) -> CollisionGroups:
    """Group the hand's collision geoms by finger from the tree below ``base_body`` (no hand-specific lists)."""
    weld = model.body_weldid[base_body]
    palm_bodies = {b for b in range(model.nbody) if model.body_weldid[b] == weld and b not in skip_bodies}
    if weld == 0:  # fixed base: the palm is every body welded to the world, less the world itself
        palm_bodies = {b for b in palm_bodies if b != 0}
    children: dict[int, list[int]] = {}
    for b in range(1, model.nbody):
        children.setdefault(int(model.body_parentid[b]), []).append(b)
    geoms_of: dict[int, list[int]] = {}
    for g in range(model.ngeom):
        if _is_collision_geom(model, g):
            geoms_of.setdefault(int(model.geom_bodyid[g]), []).append(g)
    fingers, roots, finger_bodies = {}, {}, {}
    for parent in sorted(palm_bodies):
        for root in children.get(parent, []):
            if root in palm_bodies or root in skip_bodies:
                continue
            stack, bodies = [root], []
            while stack:
                b = stack.pop()
                bodies.append(b)
                stack.extend(children.get(b, []))
            geoms = tuple(g for b in sorted(bodies) for g in geoms_of.get(b, []))
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, root) or f"body{root}"
            finger_bodies[name] = tuple(sorted(bodies))
            if geoms:
                fingers[name] = geoms
                root_weld = model.body_weldid[root]
                roots[name] = tuple(g for g in geoms if model.body_weldid[model.geom_bodyid[g]] == root_weld)
    palm = tuple(g for b in sorted(palm_bodies) for g in geoms_of.get(b, []))
    return CollisionGroups(palm=palm, fingers=fingers, finger_roots=roots, finger_bodies=finger_bodies)


def pair_distances(model: mujoco.MjModel, data: mujoco.MjData, pairs: np.ndarray, distmax: float = 0.01) -> np.ndarray:
    """Signed distance [m] of each geom pair (negative: penetration depth) at the current kinematics, by
    ``mj_geomDistance``, capped at ``distmax`` (pairs whose bounding spheres are farther apart are skipped as
    ``distmax``). Run ``mj_kinematics`` first."""
    out = np.full(len(pairs), float(distmax))
    if not len(pairs):
        return out
    g1, g2 = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(data.geom_xpos[g1] - data.geom_xpos[g2], axis=1)
    near = np.nonzero(d <= model.geom_rbound[g1] + model.geom_rbound[g2] + distmax)[0]
    fromto = np.empty(6)
    for i in near:
        out[i] = mujoco.mj_geomDistance(model, data, int(g1[i]), int(g2[i]), distmax, fromto)
    return out


def penetration_depths(model: mujoco.MjModel, data: mujoco.MjData, pairs: np.ndarray) -> np.ndarray:
    """Penetration depth [m] (>= 0) of each geom pair at the current kinematics."""
    return np.maximum(0.0, -pair_distances(model, data, pairs, 0.0))


# -- geometry: fingertip surface points and an object to avoid -----------------------------------------
def _support(model: mujoco.MjModel, data: mujoco.MjData, g: int, direction: np.ndarray) -> np.ndarray:
    """World point of geom ``g`` furthest along ``direction`` (primitives and meshes)."""
    R = data.geom_xmat[g].reshape(3, 3)
    u = R.T @ direction
    s = model.geom_size[g]
    kind = model.geom_type[g]
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_SPHERE:
        local = s[0] * u
    elif kind == G.mjGEOM_CAPSULE:
        local = np.array([0, 0, np.sign(u[2]) * s[1]]) + s[0] * u
    elif kind == G.mjGEOM_CYLINDER:
        radial = np.array([u[0], u[1], 0.0])
        norm = np.linalg.norm(radial)
        local = np.array([0, 0, np.sign(u[2]) * s[1]]) + (s[0] * radial / norm if norm > 1e-12 else 0)
    elif kind == G.mjGEOM_ELLIPSOID:
        local = s**2 * u / np.linalg.norm(s * u)
    elif kind == G.mjGEOM_BOX:
        local = np.sign(u) * s
    elif kind == G.mjGEOM_MESH:
        mesh = model.geom_dataid[g]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        verts = model.mesh_vert[start:start + count]
        local = verts[np.argmax(verts @ u)]
    else:
        local = np.zeros(3)
    return data.geom_xpos[g] + R @ local


def tip_surface_points(model: mujoco.MjModel, data: mujoco.MjData, frames: list[tuple[str, int]]) -> list[np.ndarray | None]:
    """For each (kind, id) frame: the point (world, at the current kinematics) of its link's collision geoms furthest
    along the finger, i.e. from the link's joint through the frame origin; None when the link has no geoms."""
    out = []
    for kind, i in frames:
        body = model.site_bodyid[i] if kind == "site" else i
        origin = data.site_xpos[i] if kind == "site" else data.xpos[i]
        weld = model.body_weldid[body]
        geoms = [g for g in range(model.ngeom) if model.body_weldid[model.geom_bodyid[g]] == weld
                 and _is_collision_geom(model, g)]
        if not geoms:
            out.append(None)
            continue
        anchor = data.xpos[weld]
        direction = origin - anchor
        if np.linalg.norm(direction) < 1e-6:
            direction = np.mean(data.geom_xpos[geoms], axis=0) - anchor
        direction /= max(np.linalg.norm(direction), 1e-12)
        points = [_support(model, data, g, direction) for g in geoms]
        out.append(max(points, key=lambda p: float(p @ direction)))
    return out


def _add_object(mj: mujoco.MjSpec, obstacle: mujoco.MjSpec | str | Path) -> mujoco.MjsBody:
    """Copy the rigid geoms of ``obstacle`` (an MjSpec or MJCF path; its first body is the object frame) into a
    mocap body ``t2r_object`` of ``mj``."""
    src = mujoco.MjSpec.from_file(str(obstacle)) if isinstance(obstacle, (str, Path)) else obstacle
    try:
        model = src.compile()
    except ValueError as exc:
        raise T2RError(f"the object model does not compile: {exc}") from None
    if model.nbody < 2:
        raise T2RError("the object model has no body: put its geoms in a body (the object frame)")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    body = mj.worldbody.add_body(name=OBJECT_BODY, mocap=True)
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0 and _is_collision_geom(model, g)]
    copy_geoms(mj, body, model, data, geoms, _body_matrix(data, 1))
    return body


def object_spec(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> mujoco.MjSpec:
    """A model of ``body`` alone (its collision geoms in one body, the object frame) at the kinematics of ``data``:
    the ``obstacle`` of a retargeter, cut from a whole scene."""
    out = mujoco.MjSpec()
    geoms = [g for g in np.nonzero(model.geom_bodyid == body)[0] if _is_collision_geom(model, g)]
    copy_geoms(out, out.worldbody.add_body(name=OBJECT_BODY), model, data, geoms, _body_matrix(data, body))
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


class ObjectSurface:
    """Nearest points on an object's collision surface (primitives and convex meshes, by `mujoco.mj_geomDistance`
    from a point probe), in the object frame.

        surface = ObjectSurface(obstacle)
        point, distance, normal = surface.nearest(p_obj, max_distance=0.05)   # distance < 0 inside
    """

    PROBE_RADIUS = 1e-4

    def __init__(self, obstacle: mujoco.MjSpec | str | Path):
        mj = mujoco.MjSpec()
        _add_object(mj, obstacle)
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


class KinematicReference:
    """mink IK from human keypoints to one hand, built once per hand and option set."""

    def __init__(self, spec: HandSpec, options: RetargetOptions | None = None, *,
                 obstacle: mujoco.MjSpec | str | Path | None = None):
        self.options = opt = (options or RetargetOptions()).resolved(spec)
        if opt.keypoints == "tips":
            tips = [kp for kp in spec.keypoints if kp.human in TIPS]
            if not tips:
                raise T2RError(f"{spec.file.name}: keypoints: no fingertip correspondence (MANO 4, 8, 12, 16, 20) "
                               "for keypoints='tips'")
            file = spec.file
            spec = spec.model_copy(update={"keypoints": tips})
            spec._file = file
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
            _add_object(mj, obstacle)
        try:
            model = mj.compile()
        except ValueError as exc:
            raise T2RError(f"{spec.file.name}: model: the IK model does not compile: {exc}") from None
        self.model = model
        self.hand = HandModel(spec, model)
        self.object_mocap = -1
        if obstacle is not None:
            self.object_mocap = int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)])
        self.surface: ObjectSurface | None = None
        if opt.contact_targets:
            if obstacle is None:
                raise T2RError("contact_targets need the object: pass obstacle=... (an MJCF or MjSpec of the object) "
                               "and its pose with every frame")
            self.surface = ObjectSurface(obstacle)
        self.human_index = np.array([kp.human for kp in spec.keypoints])
        self._rows_of_human = {int(h): r for r, h in enumerate(self.human_index)}
        """human keypoint index -> row of the targets (the pinch projection looks rows up by keypoint)."""
        self.frames = self._frames()
        self.configuration = mink.Configuration(model)
        data = self.configuration.data

        # rest pose (posture target): the model's qpos0, hand joints inside their limits, base at the origin
        self.q_rest = model.qpos0.copy()
        self.q_rest[self.hand.qpos_adr] = np.clip(self.q_rest[self.hand.qpos_adr], self.hand.lower, self.hand.upper)
        self.configuration.update(self.q_rest)
        base = self.hand.base_body_id
        self.T_wrist_base = spec.base.mount.matrix()
        self.T_ik_base0 = _body_matrix(data, base)
        self.T_ik_wrist0 = self.T_ik_base0 @ invert(self.T_wrist_base)
        """Fixed wrist: the operator frame in the IK world."""
        self.root_body = int(model.body_rootid[base])
        T_root = _body_matrix(data, self.root_body)
        self.T_root_base = invert(T_root) @ self.T_ik_base0
        parent = model.body_parentid[self.root_body]
        self.T_root0 = invert(_body_matrix(data, parent)) @ T_root  # rest pose of the root in its parent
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
        if model.neq:
            self.tasks.append(mink.EqualityConstraintTask(model, cost=1e3))  # mimic joints
        self.groups = collision_groups(model, base, skip_bodies=self._object_bodies())
        self.collision = self._collision_limit()
        self._finger_parts = self._fingers()
        self._weighted_rows = np.array([r for r, kp in enumerate(spec.keypoints) if kp.weight > 0], int)
        self._keypoint_error: np.ndarray | None = None
        self._finger_weight = np.array([np.sqrt(np.sum(weights[rows] ** 2)) for _, rows in self._finger_parts])
        tips = [r for r, kp in enumerate(spec.keypoints) if kp.human in TIPS and kp.weight > 0]
        names = {THUMB_TIP: "thumb", **FINGER_TIPS}
        self._contact_rows = [(r, int(spec.keypoints[r].human), names[int(spec.keypoints[r].human)]) for r in tips
                              if self.frames[r][0] == "site" and mujoco.mj_id2name(
                                  model, mujoco.mjtObj.mjOBJ_SITE, self.frames[r][1]).startswith(SURFACE_SITE_PREFIX)]
        """(target row, human keypoint, finger) of the fingertips that contact targets may move."""
        self._error_rows = np.array(tips or [r for r, kp in enumerate(spec.keypoints) if kp.weight > 0], int)

        # joint limits as bounds on the step (hinges and slides; a bound of 1e30 is none)
        self._qlo, self._qhi = np.full(model.nv, -1e30), np.full(model.nv, 1e30)
        scalar = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        for j in range(model.njnt):
            if model.jnt_limited[j] and int(model.jnt_type[j]) in scalar:
                self._qlo[model.jnt_dofadr[j]], self._qhi[model.jnt_dofadr[j]] = model.jnt_range[j]
        self._dof_qpos = np.array([model.jnt_qposadr[model.dof_jntid[v]] for v in range(model.nv)])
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

    def _fingers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per finger with keypoints: (qpos addresses of its hand joints, its keypoint rows)."""
        model, out = self.model, []
        frame_body = [model.site_bodyid[i] if kind == "site" else i for kind, i in self.frames]
        hand_adr = set(self.hand.qpos_adr.tolist())
        for bodies in self.groups.finger_bodies.values():
            adr = [int(model.jnt_qposadr[j]) for j in range(model.njnt) if model.jnt_bodyid[j] in bodies
                   and int(model.jnt_qposadr[j]) in hand_adr]
            rows = [r for r, b in enumerate(frame_body) if b in bodies]
            if adr and rows:
                out.append((np.array(adr), np.array(rows)))
        return out

    def _object_bodies(self) -> set[int]:
        if self.object_mocap < 0:
            return set()
        return {int(np.nonzero(self.model.body_mocapid == self.object_mocap)[0][0])}

    def _collision_limit(self) -> ContactAvoidanceLimit | None:
        opt, model = self.options, self.model
        objects = self._object_bodies()
        object_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in objects]
        self.ignored_pairs: set[tuple[int, int]] = set()
        """Geom pairs that touch in the rest pose (the model's design): not avoided."""
        if not opt.collision and not object_geoms:
            model.geom_contype[:] = 0
            model.geom_conaffinity[:] = 0
            return None
        fingers = list(self.groups.fingers.values())
        if len(fingers) > 29:
            raise T2RError(f"{self.spec.file.name}: collision avoidance supports up to 29 fingers, the hand has {len(fingers)}")
        bits = [1 << (i + 1) for i in range(len(fingers))]
        all_fingers = sum(bits)
        contype = np.zeros(model.ngeom, int)
        conaff = np.zeros(model.ngeom, int)
        obj = OBJECT_BIT if object_geoms else 0
        finger_obj = 0 if opt.contact_targets else obj  # contact targets lie inside the object: fingers may enter
        for bit, geoms in zip(bits, fingers):
            contype[list(geoms)] = bit
            conaff[list(geoms)] = ((all_fingers & ~bit) | PALM_BIT if opt.collision else 0) | finger_obj
        palm = list(self.groups.palm)
        contype[palm] = PALM_BIT
        conaff[palm] = (all_fingers if opt.collision else 0) | obj
        contype[object_geoms] = OBJECT_BIT
        conaff[object_geoms] = (0 if opt.contact_targets else all_fingers) | PALM_BIT
        model.geom_contype[:] = contype
        model.geom_conaffinity[:] = conaff
        _refresh_body_collision(model)
        # contacts of the rest pose are the model's design (overlapping boxes), not collisions to avoid
        model.geom_margin[:] = 0.0
        data = mujoco.MjData(model)
        data.qpos[:] = self.q_rest
        if self.object_mocap >= 0:
            data.mocap_pos[self.object_mocap] = [1e3, 1e3, 1e3]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        ignore = {tuple(sorted(map(int, data.contact.geom[c]))) for c in range(data.ncon) if data.contact.dist[c] < 0}
        if ignore:
            log.debug("%s: %d geom pairs touch at rest and are not avoided", self.spec.name, len(ignore))
        model.geom_margin[:] = np.where(contype > 0, 0.5 * opt.collision_detection_m, 0.0)
        model.geom_condim[:] = 1  # frictionless: one constraint row per contact, its normal (see ContactAvoidanceLimit)
        _refresh_body_collision(model)
        min_distance = np.full(model.ngeom, opt.collision_min_distance_m)
        min_distance[object_geoms] = opt.object_min_distance_m
        self.ignored_pairs = ignore
        return ContactAvoidanceLimit(model, gain=opt.collision_gain, detection=opt.collision_detection_m,
                                     min_distance=min_distance, ignore=ignore)

    # -- state --
    def reset(self, q: np.ndarray | None = None) -> None:
        """Back to the rest pose (or ``q`` (dof,)); the next step is a cold start."""
        qpos = self.q_rest.copy()
        if q is not None:
            qpos[self.hand.qpos_adr] = np.clip(q, self.hand.lower, self.hand.upper)
        self.configuration.update(qpos)
        self._cold = True
        self._pressed = False
        self._lm = self.options.damping
        self._q_base_prev: np.ndarray | None = None
        self._targets = self.keypoint_positions()

    def cold_start(self) -> None:
        """Solve the next frame as a cold start (several seeds, the current pose first)."""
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
        if opt.pinch and THUMB_TIP in rows:
            thumb = rows[THUMB_TIP]
            thumb_shift, total = np.zeros(3), 0.0
            for human, finger in FINGER_TIPS.items():
                if human not in rows:
                    continue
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
        if self.floating or self.object_mocap >= 0:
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
        q = np.clip(hand_q, self.hand.lower, self.hand.upper)
        clipped = not np.array_equal(q, hand_q)
        data.qpos[self.hand.qpos_adr] = q
        q_base = base_pose = None
        if self.floating:
            base_q = data.qpos[self.base_qpos_adr]
            q_base = np.clip(base_q, self._base_lo, self._base_hi)
            clipped |= not np.array_equal(q_base, base_q)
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
            err = np.sqrt(np.einsum("ij,ij->i", self._keypoint_error, self._keypoint_error))
        if self.floating:
            base_pose = matrix_to_pose(_body_matrix(data, self.hand.base_body_id))
        error = float(err[self._error_rows].max()) if len(self._error_rows) else 0.0
        rows = self.collision.last_rows if self.collision is not None else 0
        return StepResult(q=q.copy(), q_base=q_base, base_pose=base_pose, iterations=done, error_m=error,
                          ik_ms=1e3 * (time.perf_counter() - t0), collision_rows=rows, pinch=pinch, contact=contact)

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

    def cost(self) -> float:
        """The IK objective now: the sum of squared weighted task errors."""
        return self._residual()[3]

    def _residual(self, jacobian: bool = True) -> tuple[np.ndarray | None, np.ndarray, float, float, np.ndarray | None]:
        """Stacked weighted task Jacobians W and errors e (mink's), their LM term, the objective, and the keypoint
        errors (n, 3) [m], at the current configuration. With one fused keypoint task and ``jacobian=False``, W is
        None (`_with_jacobian` adds it while the configuration has not moved): a trial step needs only its cost,
        and the Jacobian is the larger part of a residual."""
        conf = self.configuration
        self._aim_frame_tasks()
        if len(self.tasks) == 1 and not jacobian and isinstance(self.tasks[0], KeypointTask):
            e, mu = self.tasks[0].compute_qp_error(conf)
            W = None
        elif len(self.tasks) == 1:
            W, e, mu = self.tasks[0].compute_qp_residual(conf)
        else:
            Ws, es, mu = [], [], 0.0
            for task in self.tasks:
                Wt, et, m = task.compute_qp_residual(conf)
                Ws.append(Wt)
                es.append(et)
                mu += m
            W, e = np.vstack(Ws), np.concatenate(es)
        cost = float(e @ e)
        if self._posture_w2 is not None:
            d = conf.data.qpos[self._dof_qpos] - self._q_rest_dof
            cost += float(self._posture_w2 @ (d * d))
        task = self.keypoint_tasks[0]
        if isinstance(task, KeypointTask):
            kp_error = task.last_error.reshape(-1, 3)
        else:
            kp_error = self.keypoint_positions() - self._targets
        self._keypoint_error = kp_error
        return W, e, mu, cost, kp_error

    def _with_jacobian(self, res: tuple) -> tuple:
        """``res`` of `_residual` with its Jacobian, computed now if it was left out (at the same configuration)."""
        if res[0] is not None:
            return res
        return (self.tasks[0].weighted_jacobian(self.configuration), *res[1:])

    def objective(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, c) of one IK step at the current configuration, as ``mink.build_ik`` assembles them (stacked weighted
        task residuals plus the LM damping on the diagonal); the fused path adds the posture task's terms
        (``cost^2`` on the diagonal, ``cost^2 (q - q_rest)``) directly."""
        return self._hessian(*self._residual()[:3])

    def _hessian(self, W: np.ndarray, e: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray]:
        H = W.T @ W
        c = -(e @ W)
        diag = self._lm + mu
        if self._posture_w2 is not None:
            diag = diag + self._posture_w2
            c += self._posture_w2 * (self.configuration.data.qpos[self._dof_qpos] - self._q_rest_dof)
        H.flat[:: self.model.nv + 1] += diag
        return H, c

    def _iterate(self, n: int, *, redetect: bool = False) -> int:
        """Up to ``n`` Levenberg-Marquardt iterations: a step that raises the objective is undone and the damping
        grows (x4), unless it measurably gets a penetrating pair out; an accepted one shrinks it (x0.5, down to
        ``options.damping``). Unreachable targets otherwise make full Gauss-Newton steps oscillate. The collision
        rows are found once, at the first iteration, and re-linearised for the next ones (``h - G (q - q_first)``)
        until the joints have moved ``REDETECT_STEP`` (``redetect``: found anew every iteration).
        Stops early when the keypoints are within ``tolerance_m``, or an iteration gains less than ``converged``."""
        data, opt, model = self.configuration.data, self.options, self.model
        res = self._residual(jacobian=False)
        cost = res[3]
        self._pressed = False
        """Whether the last accepted step left a pair at its minimum distance (then worth a check for penetration)."""
        if self._close_enough():
            return 0
        G = h0 = dist0 = None
        if self.collision is not None:
            G, h0, dist0 = self._collision_rows()
        h, dist = h0, dist0
        q_first = data.qpos.copy()
        moved = np.zeros(model.nv)
        done = 0
        for done in range(1, n + 1):
            if G is not None and done > 1:
                mujoco.mj_differentiatePos(model, moved, 1.0, q_first, data.qpos)
                if redetect or np.abs(moved).max() > REDETECT_STEP:
                    G, h0, dist0 = self._collision_rows()
                    q_first[:] = data.qpos
                    h, dist = h0, dist0
                else:
                    h, dist = h0 - G @ moved, dist0 - G @ moved
            res = self._with_jacobian(res)
            dq = self._qp_step(*self._hessian(*res[:3]), G, h)
            saved = data.qpos.copy()
            mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
            self.configuration.update()
            trial = self._residual(jacobian=False)
            if trial[3] > cost * (1 + 1e-9) + 1e-15:
                # a worse objective is worth it only to get out of a penetration, and only if it really does
                depth = -float(dist.min()) if dist is not None and len(dist) else 0.0
                if not (depth > 0 and self._penetration() < 0.9 * depth):
                    data.qpos[:] = saved
                    self.configuration.update()
                    self._keypoint_error = res[4]
                    self._lm = min(self._lm * 4.0, LM_DAMPING_MAX)
                    continue
            gain, cost, res = cost - trial[3], trial[3], trial
            if dist is not None and len(dist):  # a pair ends (by the rows) at or inside its minimum distance
                self._pressed = bool((dist - G @ dq).min() < self.options.collision_min_distance_m + 5e-4)
            self._lm = max(self._lm * 0.5, opt.damping)
            if np.abs(dq).max() < opt.step_tolerance or gain < opt.converged * (cost + gain) \
                    or self._close_enough():
                break
        return done

    def _close_enough(self) -> bool:
        """Every weighted keypoint within ``tolerance_m`` of its target (as of the last residual)."""
        e = self._keypoint_error
        if e is None:
            return False
        return bool(np.einsum("ij,ij->i", e, e)[self._weighted_rows].max() < self.options.tolerance_m ** 2)

    def _cold_solve(self, targets: np.ndarray) -> int:
        """Solve from several seeds (the current pose, mid-range, random) and keep each finger's joints from the seed
        that brought its keypoints closest; when that mix makes fingers collide, keep the best collision-free seed."""
        opt, data, hand = self.options, self.configuration.data, self.hand
        start = data.qpos.copy()
        rng = np.random.default_rng(0)

        def seeds():
            yield start[hand.qpos_adr].copy()
            yield 0.5 * (hand.lower + hand.upper)
            while True:  # random seeds, collision-free where the hand allows it
                for _ in range(20):
                    seed = rng.uniform(hand.lower, hand.upper)
                    data.qpos[hand.qpos_adr] = seed
                    self.configuration.update()
                    if self._penetration() == 0.0:
                        break
                yield seed

        mixed = start.copy()
        best_err = np.full(len(self._finger_parts), np.inf)
        solutions: list[tuple[float, float, np.ndarray]] = []  # (penetration, error, qpos)
        total = 0
        for seed in itertools.islice(seeds(), opt.cold_seeds):
            data.qpos[:] = start
            data.qpos[hand.qpos_adr] = seed
            self.configuration.update()
            total += self._iterate(opt.first_iterations)
            err = np.linalg.norm(self.keypoint_positions() - targets, axis=1)
            solutions.append((self._penetration(), float(err.max()), data.qpos.copy()))
            for f, (adr, rows) in enumerate(self._finger_parts):
                e = float(np.sqrt(np.sum((self._weights[rows] * err[rows]) ** 2)))  # the finger's share of the objective
                if e < best_err[f] - 1e-9:
                    best_err[f] = e
                    mixed[adr] = data.qpos[adr]
            if np.all(best_err < opt.cold_tolerance_m * self._finger_weight):
                break
        mixed[self.base_qpos_adr] = data.qpos[self.base_qpos_adr]
        data.qpos[:] = mixed
        self.configuration.update()
        if self._penetration() > COLD_PENETRATION_M:
            data.qpos[:] = min(solutions, key=lambda s: (s[0] > COLD_PENETRATION_M, s[1]))[2]
            self.configuration.update()
        return total + self._iterate(opt.first_iterations)

    def _penetration(self) -> float:
        """Deepest penetration [m] among the avoided pairs now (0 without collision avoidance)."""
        if self.collision is None:
            return 0.0
        _, dist, _, _ = self.collision.contacts(self.configuration.data)
        return float(max(0.0, -dist.min())) if len(dist) else 0.0

    def _base_dofs(self) -> np.ndarray:
        return np.array([self.model.jnt_dofadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                         for n in BASE_JOINTS])


    def _aim_frame_tasks(self) -> None:
        """A position-only FrameTask must aim at the frame's own current rotation, or the SE(3) log bends the
        position error by the (zero-cost) rotation error."""
        if self.options.fused_tasks:
            return
        data = self.configuration.data
        for task, (kind, i), p in zip(self.keypoint_tasks, self.frames, self._targets):
            xmat = data.site_xmat[i] if kind == "site" else data.xmat[i]
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(xmat.reshape(3, 3)), p))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint-limit bounds on the step (mink's ``ConfigurationLimit`` as simple bounds): ``gain (limit - q)``."""
        q = self.configuration.data.qpos[self._dof_qpos]
        gain, step = self.options.limit_gain, self._max_step
        return np.maximum(gain * (self._qlo - q), -step), np.minimum(gain * (self._qhi - q), step)

    def _collision_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """G, h of the collision limit now, and each row's distance [m]."""
        con = self.collision.compute_qp_inequalities(self.configuration, 1.0)
        if con.inactive:
            return np.zeros((0, self.model.nv)), np.zeros(0), np.zeros(0)
        return con.G, con.h, self.collision.last_dist

    def qp(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The QP of one IK step at the current configuration: min 1/2 dq'H dq + c'dq, lo <= dq <= hi, G dq <= h
        (G, h: the collision rows, soft constraints)."""
        H, c = self.objective()
        lo, hi = self.bounds()
        G, h, _ = self._collision_rows() if self.collision is not None else (self._no_rows, np.zeros(0), None)
        return H, c, lo, hi, G, h

    def _qp_step(self, H: np.ndarray, c: np.ndarray, G: np.ndarray | None, h: np.ndarray | None) -> np.ndarray:
        lo, hi = self.bounds()
        if G is not None and len(h):
            lower = np.concatenate([lo, _UNBOUNDED_BELOW[:len(h)] if len(h) <= len(_UNBOUNDED_BELOW)
                                    else np.full(len(h), -1e30)])
            x, _, exitflag, _ = daqp.solve(H, c, G, np.concatenate([hi, h]), lower)
            if exitflag >= 1:
                return np.asarray(x)
            # pushing every penetrating pair out and the joint limits disagree: only forbid going deeper
            x, _, exitflag, _ = daqp.solve(H, c, G, np.concatenate([hi, np.maximum(h, 0.0)]), lower)
            if exitflag >= 1:
                return np.asarray(x)
        x, _, exitflag, _ = daqp.solve(H, c, self._no_rows, hi, lo)
        return np.asarray(x) if exitflag >= 1 else np.zeros(self.model.nv)

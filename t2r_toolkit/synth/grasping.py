"""Fit a grasp style to an object on one person's hand: how wide to open, and where the object sits in the hand.

A `GraspPlan` says, in the operator frame of this hand, where the object's grasp point lies once the fingers
touch it (``centre_op``), along which axis the fingers close on it (``axis_op``) and where the palm faces
(``palm_op``), with the style's preshape opened just wide enough for the object (``style``):

    plan = plan_grasp(params, "right", GRASPS["pinch"], width=0.06)
    R = align(plan.axis_op, plan.palm_op, axis_world, palm_world)     # motion.align
    T_world_wrist = transform(R, grasp_point_world - R @ plan.centre_op)

Pad grasps (pinch, tripod) close the thumb pad onto the other fingers' pads; the lateral pinch closes the thumb
pad onto the radial side of the curled index; for those, the plan is found by forward kinematics over the
style's closing motion (extrapolated below its preshape to open wider). A power grasp holds the object against
the palm: its grasp point is on the palm's midline near the knuckles, its axis the knuckle line (an object's
long axis lies across the palm).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.synth.human import FINGERS, GraspStyle, HumanHandParams, build_human_hand

PAD_AT = 0.62
"""Where a fingertip's pad is, as a fraction of the distal phalanx from its joint (its palmar surface there)."""
MIN_CLEARANCE = 0.008
"""[m] the least a preshape must open beyond the object for the fingers to come down around it."""
ALPHAS = np.linspace(-1.0, 1.0, 201)
"""The closing fractions searched: below 0 opens past the style's preshape."""


@dataclass(frozen=True, eq=False)
class GraspPlan:
    """A style fitted to an object's width on one hand (operator-frame quantities, metres)."""

    style: GraspStyle
    """The style with its preshape opened to ``width + clearance`` (`GraspCloser` closes from there)."""
    centre_op: np.ndarray
    """(3,) where the object's grasp point is at first contact."""
    axis_op: np.ndarray
    """(3,) unit closing axis: thumb -> fingers (pad and lateral grasps); the knuckle line for a power grasp."""
    palm_op: np.ndarray
    """(3,) unit, orthogonal to ``axis_op``: the side the palm faces."""
    width: float
    """[m] the object's extent along ``axis_op`` the plan was fitted to."""
    contact_alpha: float
    """The style's closing fraction at first contact (nan for a power grasp)."""
    open_alpha: float
    """The closing fraction of the widened preshape (<= 0)."""


@lru_cache(maxsize=16)
def _hand(params: HumanHandParams, side: str):
    model, hand = build_human_hand(params, side=side)
    return model, hand, mujoco.MjData(model)


def _distal(model, finger: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"human/{finger}_distal")


def _pad(model, data, params: HumanHandParams, finger: str) -> np.ndarray:
    k = FINGERS.index(finger)
    r, L = ((params.thumb_radii[2], params.thumb_lengths[2]) if k == 0
            else (params.finger_radii[k - 1][2], params.finger_lengths[k - 1][2]))
    b = _distal(model, finger)
    return data.xpos[b] + data.xmat[b].reshape(3, 3) @ (params.scale * np.array([r, 0.0, PAD_AT * L]))


def _index_side(model, data, params: HumanHandParams, point: np.ndarray) -> np.ndarray:
    """The point on the index finger's flesh (its three capsules) closest to ``point``."""
    best, best_d = None, np.inf
    for k, seg in enumerate(("proximal", "middle", "distal")):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"human/index_{seg}")
        L, r = params.scale * params.finger_lengths[0][k], params.scale * params.finger_radii[0][k]
        a, z = data.xpos[b], data.xmat[b].reshape(3, 3)[:, 2]
        s = np.clip((point - a) @ z, 0.0, L - (r if seg == "distal" else 0.0))
        c = a + s * z
        d = np.linalg.norm(point - c) - r
        if d < best_d:
            best, best_d = c + r * (point - c) / np.linalg.norm(point - c), d
    return best


def _pad_geometry(params, side, style: GraspStyle):
    """(alphas, gap (A,), centre (A, 3), axis (A, 3)) in the operator frame over the closing motion."""
    model, hand, data = _hand(params, side)
    gaps, centres, axes = [], [], []
    for a in ALPHAS:
        q = hand.clip(style.preshape + a * (style.closed - style.preshape))
        hand.set_q(data, hand.coupled(q))
        mujoco.mj_kinematics(model, data)
        T = hand.operator_frame(data)
        thumb = _pad(model, data, params, "thumb")
        if style.name == "lateral":  # the thumb pad closes onto the side of the curled index
            other = _index_side(model, data, params, thumb)
        else:
            other = np.mean([_pad(model, data, params, f) for f in style.fingers if f != "thumb"], axis=0)
        d = other - thumb
        gaps.append(np.linalg.norm(d))
        centres.append(((thumb + other) / 2 - T[:3, 3]) @ T[:3, :3])
        axes.append((d / np.linalg.norm(d)) @ T[:3, :3])
    return np.array(gaps), np.array(centres), np.array(axes)


def plan_grasp(params: HumanHandParams, side: str, style: GraspStyle, width: float, *,
               clearance: float = 0.025, depth: float | None = None) -> GraspPlan:
    """Fit ``style`` to an object ``width`` [m] across its closing axis (power: ``depth`` [m] is its extent
    along the palm normal, default ``width``); the preshape opens to ``width + clearance``."""
    if style.palm:
        return _power_plan(params, side, style, width, width if depth is None else depth)
    gaps, centres, axes = _pad_geometry(params, side, style)
    lo = int(np.argmin(gaps))  # the pads meet (or come closest) here; opening is towards smaller alpha
    opening = slice(0, lo + 1)
    g = gaps[opening]
    if g.max() < width + MIN_CLEARANCE:
        raise T2RError(f"grasp style {style.name!r} opens to {1000 * g.max():.0f} mm at most on this hand: too "
                       f"narrow for an object {1000 * width:.0f} mm wide")
    clearance = min(clearance, float(g.max()) - width)  # a lateral pinch opens little: approach closer
    if g.min() > width:
        raise T2RError(f"grasp style {style.name!r}: the object ({1000 * width:.0f} mm) is thinner than the "
                       f"closest the pads come ({1000 * g.min():.0f} mm)")
    # gaps shrink monotonically on the opening branch (alpha from -1 to lo): interpolate alpha at a gap
    order = np.argsort(g)
    contact = float(np.interp(width, g[order], ALPHAS[opening][order]))
    open_alpha = min(0.0, float(np.interp(width + clearance, g[order], ALPHAS[opening][order])))
    k = int(np.argmin(np.abs(ALPHAS - contact)))
    axis = axes[k] / np.linalg.norm(axes[k])
    palm = np.array([1.0, 0.0, 0.0]) - axis * axis[0]
    _, hand, _ = _hand(params, side)
    wide = hand.clip(style.preshape + open_alpha * (style.closed - style.preshape))
    wide.flags.writeable = False
    return GraspPlan(replace(style, preshape=wide), centres[k].copy(), axis, palm / np.linalg.norm(palm),
                     float(width), contact, open_alpha)


POWER_CENTRE = (0.0, -0.02, 0.072)
"""(palm offset, y, z) [m at scale 1] of a power grasp's object axis: on the palm's midline, a little towards the
little finger, just below the knuckle line where a handle lies in the hand (the distal palmar crease)."""
POWER_GAP = 0.0
"""[m] the object starts this far off the palm; the closing fingers pull it in."""


def _power_plan(params, side, style, width, depth) -> GraspPlan:
    s = params.scale
    sign = 1.0 if side == "right" else -1.0
    x = params.palm_thickness * s / 2 + params.palm_palmar_offset * s + depth / 2 + POWER_GAP
    centre = np.array([x, sign * POWER_CENTRE[1] * s, POWER_CENTRE[2] * s])
    return GraspPlan(style, centre, np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), float(width),
                     float("nan"), 0.0)


def wrist_for(plan: GraspPlan, point_world, axis_world, palm_world) -> np.ndarray:
    """T_world_wrist (4, 4) that puts the plan's grasp point at ``point_world`` [m] with its closing axis along
    ``axis_world`` and the palm facing as near ``palm_world`` as that allows."""
    from t2r_toolkit.synth.motion import align, transform

    R = align(plan.axis_op, plan.palm_op, axis_world, palm_world)
    return transform(R, np.asarray(point_world, float) - R @ plan.centre_op)

"""The human hand's MuJoCo model, built with `mujoco.MjSpec` (uncompiled): joints, flesh, sites, actuators.

The hand is built in its *operator frame* (origin at the wrist, z towards the middle MCP, x out of the palm,
y towards the thumb for a right hand, towards the little finger for a left hand); a left hand is the right one
mirrored through its xz-plane (`mirror_pos`, `mirror_axis`, `mirror_quat`: positions flip y, rotation axes
flip x and z, so the same angle is the same anatomical motion). Like a robot hand it rides on a 6-DoF
floating base (3 slides + 3 hinges on the palm, position actuators, gravity compensated: the demonstrator's
arm); every joint has a position actuator (its "muscles"). Flesh is capsules (phalanges; the thumb
metacarpal with the thenar eminence) and a box (palm) with skin-soft contact. Sites ``kp_00`` ... ``kp_20``
mark the 21 MANO keypoints at the joint centres and fingertips; ``taxel_<part>_r<row>c<col>_s<slot>`` sites on
the palmar skin carry the glove's slots (`t2r_toolkit.synth.human.glove`). `t2r_toolkit.synth.human.hand` attaches it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.model import BASE_JOINTS
from t2r_toolkit.synth.human.glove import FINGERS, Glove, load_glove, place_taxels
from t2r_toolkit.synth.human.params import HumanHandParams

Side = str  # "right" | "left"
KEYPOINT_SITES = tuple(f"kp_{i:02d}" for i in range(21))
SEGMENTS = ("proximal", "middle", "distal")
THUMB_SEGMENTS = ("metacarpal", "proximal", "distal")

# -- joints: (name, local axis in the RIGHT hand, range [rad], kp [N m/rad], torque limit [N m]) --------
# Ranges are typical active ranges of motion of adults (AAOS / goniometry tables): finger MCP -20..90 deg,
# PIP 0..105, DIP 0..80, MCP spread -15..20 (little finger 25); thumb CMC abduction -15..75 (the swing from
# beside the index to in front of the palm, opposition included) and flexion -25..50, thumb MCP -10..60,
# IP -15..80. Positive flexion curls towards the palm (for the thumb: towards its pad),
# positive spread moves a finger away from the middle finger (the middle finger: towards the thumb).
# Gains: a 2 N m MCP torque gives a ~20 N fingertip force at 0.1 m, about the force of a firm grasp.
_FLEX = (0.0, 1.0, 0.0)
_FINGER_JOINTS = (
    # suffix, axis, range, kp, torque limit
    ("mcp_abd", None, (-0.26, 0.35), 1.0, 1.0),
    ("mcp_flex", _FLEX, (-0.35, 1.57), 2.0, 2.5),
    ("pip", _FLEX, (-0.05, 1.83), 1.2, 1.5),
    ("dip", _FLEX, (-0.09, 1.40), 0.5, 0.6),
)
_SPREAD_AXIS = {"index": (-1.0, 0.0, 0.0), "middle": (-1.0, 0.0, 0.0), "ring": (1.0, 0.0, 0.0),
                "little": (1.0, 0.0, 0.0)}
_LITTLE_SPREAD = (-0.26, 0.45)
_THUMB_JOINTS = (
    ("cmc_abd", None, (-0.26, 1.31), 3.0, 3.0),
    ("cmc_flex", None, (-0.44, 0.87), 3.0, 3.0),
    ("mcp", _FLEX, (-0.17, 1.05), 1.5, 2.0),
    ("ip", _FLEX, (-0.26, 1.40), 0.8, 1.0),
)
JOINT_NAMES = (*(f"thumb_{j[0]}" for j in _THUMB_JOINTS),
               *(f"{f}_{j[0]}" for f in FINGERS[1:] for j in _FINGER_JOINTS))
"""The 20 hand joints in action order: thumb CMC abduction, CMC flexion, MCP, IP; then per finger index..little
MCP spread, MCP flexion, PIP, DIP."""
ARMATURE = 2e-4    # [kg m^2] per finger joint: tendon/muscle inertia; keeps stiff position control stable at 2 ms
DAMPING = 0.02     # [N m s/rad] passive joint damping (soft tissue)
KV = 0.02          # [N m s/rad] actuator velocity gain: with DAMPING, close to critical damping of a finger
BASE_POSITION_KP = 2000.0  # [N/m] the demonstrator's arm, as stiff as the robot hands' floating base
BASE_ROTATION_KP = 50.0    # [N m/rad]
DENSITY = 1100.0   # [kg/m^3] soft tissue and bone: gives a ~0.35 kg hand (adults: 0.6 % of body mass)
FRICTION = (1.0, 0.005, 0.0001)  # skin on dry objects: sliding ~1, a little torsional grip for pinches
SOLREF = (0.02, 1.0)  # contact time constant [s] and damping ratio: soft, critically damped
SOLIMP = (0.3, 0.95, 0.008, 0.5, 2.0)  # soft at first touch, stiffening over 8 mm of squeeze:
# ~2 mm of skin give under a 1 N fingertip press, ~1.6 mm under 5 N and ~2.7 mm under 30 N on the palm


def mirror_pos(v, side: Side) -> list[float]:
    """A position or direction of the right hand, on ``side`` (a left hand flips y)."""
    x, y, z = v
    return [x, -y if side == "left" else y, z]


def mirror_axis(a, side: Side) -> list[float]:
    """A rotation axis (axial vector) of the right hand, on ``side``: same angle, same anatomical motion."""
    x, y, z = a
    return [-x, y, -z] if side == "left" else [x, y, z]


def mirror_quat(q, side: Side) -> list[float]:
    w, x, y, z = q
    return [w, -x, y, -z] if side == "left" else [w, x, y, z]


def thumb_rest_frame(params: HumanHandParams) -> np.ndarray:
    """R_palm_thumb (3, 3) of the right hand at rest: columns x = pad normal, y = z x x, z = along the bone."""
    z = np.asarray(params.thumb_direction, float)
    z /= np.linalg.norm(z)
    x = np.asarray(params.thumb_pad_normal, float)
    x -= z * (x @ z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def joint_table(params: HumanHandParams) -> list[tuple[str, str, tuple, tuple, float, float]]:
    """Every hand joint as (joint, body, local axis of the right hand, range, kp, torque limit), action order."""
    R = thumb_rest_frame(params)
    # CMC palmar abduction swings the metacarpal about the palm's long axis, from beside the index to in front
    # of the palm, turning the pad to face the fingers (the conjunct pronation of the saddle joint); CMC
    # flexion then moves it towards the fingers in its own flexion plane, like the MCP and IP.
    local = {"cmc_abd": R.T @ np.array([0.0, 0.0, -1.0]), "cmc_flex": np.array(_FLEX)}
    out = []
    for suffix, axis, rng, kp, limit in _THUMB_JOINTS:
        body = "thumb_metacarpal" if suffix.startswith("cmc") else {"mcp": "thumb_proximal", "ip": "thumb_distal"}[suffix]
        out.append((f"thumb_{suffix}", body, tuple(local.get(suffix, axis)), rng, kp, limit))
    for finger in FINGERS[1:]:
        for suffix, axis, rng, kp, limit in _FINGER_JOINTS:
            body = {"mcp_abd": "proximal", "mcp_flex": "proximal", "pip": "middle", "dip": "distal"}[suffix]
            if suffix == "mcp_abd":
                axis, rng = _SPREAD_AXIS[finger], (_LITTLE_SPREAD if finger == "little" else rng)
            out.append((f"{finger}_{suffix}", f"{finger}_{body}", tuple(axis), rng, kp, limit))
    return out


def flexion_joints() -> dict[str, tuple[str, ...]]:
    """The joints a finger's bend sensor spans, thumb..little."""
    out = {"thumb": ("thumb_mcp", "thumb_ip")}
    out.update({f: (f"{f}_mcp_flex", f"{f}_pip", f"{f}_dip") for f in FINGERS[1:]})
    return out


_FLEXION = np.array([[float(n in joints) for n in JOINT_NAMES] for joints in flexion_joints().values()])
"""(5, 20): the joints each bend sensor sums."""


def human_hand_mjspec(params: HumanHandParams | None = None, *, side: Side = "right",
                      glove: Glove | None = None) -> mujoco.MjSpec:
    """The hand (uncompiled) on a floating base, with actuators, keypoint and taxel sites, in radians."""
    if side not in ("right", "left"):
        raise T2RError(f"unknown hand side {side!r}; expected 'right' or 'left'")
    params = HumanHandParams() if params is None else params
    glove = load_glove() if glove is None else glove
    s = params.scale
    mj = mujoco.MjSpec()
    mj.compiler.degree = False
    mj.add_text(name="side", data=side)
    mj.add_numeric(name="scale", data=[s], size=1)
    palm = mj.worldbody.add_body(name="palm")
    _flesh = {"density": DENSITY, "friction": list(FRICTION), "solref": list(SOLREF), "solimp": list(SOLIMP),
              "condim": 4, "rgba": [0.85, 0.68, 0.58, 1.0]}
    t = params.palm_thickness * s
    thumb_edge = params.palm_thumb_edge * s
    width = params.palm_width * s
    z0, z1 = params.palm_proximal_z * s, params.palm_distal_z * s
    palm.add_geom(name="palm_flesh", type=mujoco.mjtGeom.mjGEOM_BOX,
                  pos=mirror_pos([params.palm_palmar_offset * s, thumb_edge - width / 2, (z0 + z1) / 2], side),
                  size=[t / 2, width / 2, (z1 - z0) / 2], **_flesh)
    sites: dict[str, list] = {"palm": [("kp_00", [0.0, 0.0, 0.0])]}
    bodies = {"palm": palm}
    joints = {j[0]: j for j in joint_table(params)}

    def add_joint(body, name):
        _, _, axis, rng, _, _ = joints[name]
        return body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=mirror_axis(axis, side),
                              range=list(rng), damping=DAMPING, armature=ARMATURE)

    # thumb: metacarpal (CMC, 2 axes) -> proximal (MCP) -> distal (IP)
    R = thumb_rest_frame(params)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    parent = palm
    pos = np.asarray(params.thumb_cmc, float) * s
    quat = mirror_quat(q, side)
    kp = 1
    for k, (seg, length, radius) in enumerate(zip(THUMB_SEGMENTS, params.thumb_lengths, params.thumb_radii)):
        body = parent.add_body(name=f"thumb_{seg}", pos=mirror_pos(pos, side), quat=quat)
        for jname in (("thumb_cmc_abd", "thumb_cmc_flex"), ("thumb_mcp",), ("thumb_ip",))[k]:
            add_joint(body, jname)
        L, r = length * s, radius * s
        end = L - r if seg == "distal" else L
        body.add_geom(name=f"thumb_{seg}_flesh", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, 0, end],
                      size=[r, 0, 0], **_flesh)
        sites[f"thumb_{seg}"] = [(f"kp_{kp:02d}", [0.0, 0.0, 0.0])]
        kp += 1
        bodies[f"thumb_{seg}"] = body
        parent, pos, quat = body, [0.0, 0.0, L], [1.0, 0.0, 0.0, 0.0]
    sites["thumb_distal"].append((f"kp_{kp:02d}", [0.0, 0.0, params.thumb_lengths[2] * s]))
    kp += 1
    # fingers: proximal (MCP: spread, flexion) -> middle (PIP) -> distal (DIP)
    for f, finger in enumerate(FINGERS[1:]):
        parent, pos = palm, np.asarray(params.mcp[f], float) * s
        for k, seg in enumerate(SEGMENTS):
            body = parent.add_body(name=f"{finger}_{seg}", pos=mirror_pos(pos, side))
            for jname in ((f"{finger}_mcp_abd", f"{finger}_mcp_flex"), (f"{finger}_pip",), (f"{finger}_dip",))[k]:
                add_joint(body, jname)
            L, r = params.finger_lengths[f][k] * s, params.finger_radii[f][k] * s
            end = L - r if seg == "distal" else L
            body.add_geom(name=f"{finger}_{seg}_flesh", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[0, 0, 0, 0, 0, end], size=[r, 0, 0], **_flesh)
            sites[f"{finger}_{seg}"] = [(f"kp_{kp:02d}", [0.0, 0.0, 0.0])]
            kp += 1
            bodies[f"{finger}_{seg}"] = body
            parent, pos = body, [0.0, 0.0, L]
        sites[f"{finger}_distal"].append((f"kp_{kp:02d}", [0.0, 0.0, params.finger_lengths[f][2] * s]))
        kp += 1
    for body_name, entries in sites.items():
        for name, p in entries:
            bodies[body_name].add_site(name=name, pos=mirror_pos(p, side), size=[0.003 * s, 0, 0], group=3,
                                       rgba=[0.1, 0.4, 0.9, 1.0])
    for taxel in place_taxels(params, glove.sides[side], glove):
        bodies[taxel.body].add_site(name=taxel.site, pos=mirror_pos(taxel.pos, side), size=[0.0015 * s, 0, 0],
                                    group=4, rgba=[0.9, 0.2, 0.2, 1.0])
    if params.dip_pip_ratio is not None:  # DIP follows PIP, as the tendons of a human finger make it
        for finger in FINGERS[1:]:
            mj.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=f"{finger}_dip", name2=f"{finger}_pip",
                            data=[0.0, params.dip_pip_ratio] + [0.0] * 10)
    _add_base(mj, palm)
    for name, _, _, rng, kp_gain, limit in joints.values():
        act = mj.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp_gain, kv=KV)
        act.ctrlrange = list(rng)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-limit, limit]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    for name in BASE_JOINTS:
        gain = BASE_POSITION_KP if name in BASE_JOINTS[:3] else BASE_ROTATION_KP
        act = mj.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=gain, kv=2 * np.sqrt(gain) * 0.3)
    return mj


def _add_base(mj: mujoco.MjSpec, palm) -> None:
    """The demonstrator's arm: the robot hands' floating base (slides x, y, z then hinges x, y, z)."""
    for name, axis in zip(BASE_JOINTS[:3], np.eye(3)):
        palm.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, range=[-2.0, 2.0], damping=5.0)
    for name, axis in zip(BASE_JOINTS[3:], np.eye(3)):
        palm.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis, range=[-2 * np.pi, 2 * np.pi],
                       damping=0.5)
    stack = [palm]
    while stack:  # the arm and the forearm muscles carry the hand's weight
        body = stack.pop()
        body.gravcomp = 1.0
        stack.extend(body.bodies)



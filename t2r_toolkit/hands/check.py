"""``t2r hands check``: is a hand file usable by every stage?

`check_hand` compiles the hand (every name resolved, `t2r_toolkit.hands.names`), then checks:

- forward kinematics: at the zero pose and random poses within the limits every keypoint
  frame is finite, within `MAX_HAND_EXTENT` of the base body, and moves with some joint;
- the compiled model against Pinocchio's own reading of the model file
  (`t2r_toolkit.hands.crosscheck`): every keypoint frame within 1 mm;
- what later stages need: tactile regions whose geoms collide, collision geometry on the
  palm and on every finger, fingertip frames beyond the finger's last joint.

Each problem is a `ConfigError` (``FILE: FIELD: message``); warnings (an identity mount, a
scale the file does not set, a cross-check that could not run) do not fail the check.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from t2r_toolkit.errors import ConfigError, ConfigErrors, T2RError
from t2r_toolkit.hands.crosscheck import FK_TOLERANCE_M, pinocchio_crosscheck
from t2r_toolkit.hands.model import HandModel, build_hand
from t2r_toolkit.hands.spec import HandSpec

MAX_HAND_EXTENT = 0.5
"""[m] no keypoint of a hand should be further than this from its base body."""
MIN_TIP_BEYOND_JOINT_M = 0.003
"""[m] a fingertip frame this close to its finger's last joint axis is the joint, not the tip."""
FINGERTIPS = (4, 8, 12, 16, 20)
"""MANO indices of the fingertips (thumb..little)."""


@dataclass
class CheckResult:
    hand: str
    problems: list[ConfigError] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    facts: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems


def check_hand(spec: HandSpec, *, samples: int = 20, seed: int = 0) -> CheckResult:
    """Compile the hand, resolve every name, check its kinematics and what the later stages need."""
    result = CheckResult(spec.name)
    try:
        hand = build_hand(spec)
    except ConfigErrors as exc:
        result.problems += exc.errors
        return result
    except ConfigError as exc:
        result.problems.append(exc)
        return result
    except T2RError as exc:
        result.problems.append(ConfigError(spec.file.name, "model", str(exc)))
        return result
    result.warnings += hand.report.warnings
    _check_kinematics(hand, result, samples=samples, seed=seed)
    cross = pinocchio_crosscheck(hand, samples=samples, seed=seed)
    file = spec.file.name
    if cross.skipped:
        result.warnings.append(f"FK cross-check skipped: {cross.skipped}")
    for frame in cross.unmatched:
        result.warnings.append(f"FK cross-check: Pinocchio has no frame {frame!r}; not compared")
    for i, kp in enumerate(spec.keypoints):
        error = cross.max_error_m.get(kp.frame)
        if error is not None and error > FK_TOLERANCE_M:
            result.problems.append(ConfigError(file, f"keypoints[{i}].frame", f"{kp.frame!r}: MuJoCo's model and "
                                   f"Pinocchio's reading of {spec.model_path.name} disagree by {error * 1e3:.1f} mm "
                                   f"(> {FK_TOLERANCE_M * 1e3:.0f} mm): a mimic coupling, fused body or frame was "
                                   "imported wrongly"))
    _check_stages(hand, result)
    result.warnings += _mimic_range_warnings(hand.model)
    mount = spec.base.mount
    if np.allclose(mount.pos, 0) and np.allclose(np.abs(mount.wxyz()[0]), 1):
        result.warnings.append("base.mount is the identity: the base body sits exactly on the human wrist frame; "
                               "measure it (or let `t2r hands new` derive it)")
    if "scale" not in spec.retarget.model_fields_set:  # a scale of 1 the file states is a choice (a small hand's)
        result.warnings.append("retarget.scale is not set (1.0): human motion is not scaled to the robot hand's size")
    model = hand.model
    frame, worst = cross.worst
    result.facts = {
        "dof": hand.dof,
        "regions": hand.region_names,
        "bodies": model.nbody - 1,
        "geoms": model.ngeom,
        "mimic_joints": hand.report.mimic_joints,
        "added_sites": hand.report.added_sites,
        "dropped_geoms": hand.report.dropped_geoms,
        "collision_fits": [{"geom": f.name, "original": f.original, "primitive": f.primitive,
                            "deviation_m": f.deviation_m} for f in hand.report.collision_fits],
        "crosscheck": {"frames": len(cross.checked), "max_error_m": worst, "worst_frame": frame,
                       "skipped": cross.skipped},
    }
    return result


def _check_kinematics(hand: HandModel, result: CheckResult, *, samples: int, seed: int) -> None:
    spec, model, data = hand.spec, hand.model, mujoco.MjData(hand.model)
    file = spec.file.name
    rng = np.random.default_rng(seed)
    lo, hi = hand.lower.copy(), hand.upper.copy()
    unlimited = ~model.jnt_limited[hand.joint_ids].astype(bool)
    lo[unlimited], hi[unlimited] = -np.pi, np.pi
    poses = [np.clip(np.zeros(hand.dof), lo, hi)] + [rng.uniform(lo, hi) for _ in range(samples)]
    tracks = []
    for q in poses:
        hand.set_q(data, q)
        mujoco.mj_kinematics(model, data)
        tracks.append(hand.keypoint_positions(data))
    tracks = np.array(tracks)  # (poses, keypoints, 3)
    base = data.xpos[hand.base_body_id]
    for i, kp in enumerate(spec.keypoints):
        where = f"keypoints[{i}].frame"
        if not np.isfinite(tracks[:, i]).all():
            result.problems.append(ConfigError(file, where, f"{kp.frame!r} has non-finite forward kinematics"))
            continue
        reach = np.linalg.norm(tracks[:, i] - base, axis=1).max()
        if reach > MAX_HAND_EXTENT:
            result.problems.append(ConfigError(file, where, f"{kp.frame!r} is {reach:.2f} m from the base body "
                                               f"(> {MAX_HAND_EXTENT} m): wrong units in the model?"))
        if np.ptp(tracks[:, i], axis=0).max() < 1e-4:
            result.problems.append(ConfigError(file, where, f"{kp.frame!r} does not move with any joint of the hand"))


def _collides(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


def _check_stages(hand: HandModel, result: CheckResult) -> None:
    """What reconstruction, the IK's collision avoidance and the teacher need of a hand."""
    spec, model = hand.spec, hand.model
    file = spec.file.name
    if not spec.tactile_regions:
        result.problems.append(ConfigError(file, "tactile_regions", "the hand declares no tactile region; eval, "
                                           "collect and the teacher compare the robot's region contacts with the "
                                           "human's: add one per fingertip and palm patch"))
    for region, cfg in spec.tactile_regions.items():
        for k, name in enumerate(cfg.geoms):
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if g >= 0 and not _collides(model, g):
                result.problems.append(ConfigError(file, f"tactile_regions.{region}.geoms[{k}]", f"geom {name!r} "
                                       "takes part in no collision (contype = conaffinity = 0): the region can "
                                       "never feel anything"))
    body_geoms: dict[int, int] = {}
    for g in range(model.ngeom):
        if _collides(model, g):
            body_geoms[int(model.geom_bodyid[g])] = body_geoms.get(int(model.geom_bodyid[g]), 0) + 1
    weld = model.body_weldid[hand.base_body_id]
    palm = [b for b in range(1, model.nbody) if model.body_weldid[b] == weld]
    if weld == 0:
        palm.append(0)
    if not any(body_geoms.get(b) for b in palm if b):
        result.problems.append(ConfigError(file, "base.body", f"{spec.base.body!r} and the bodies fixed to it carry "
                                           "no collision geometry: nothing keeps the fingers out of the palm and "
                                           "the palm feels no contact"))
    data = mujoco.MjData(model)
    hand.set_q(data, hand.clip(np.zeros(hand.dof)))
    mujoco.mj_kinematics(model, data)
    positions = hand.keypoint_positions(data)
    palm_set = set(palm)
    for i, (kp, fid) in enumerate(zip(spec.keypoints, hand.keypoint_ids)):
        if kp.human not in FINGERTIPS or kp.weight == 0:
            continue
        body = int(model.site_bodyid[fid]) if kp.type == "site" else int(fid)
        chain = []  # bodies from the tip up to the finger's first body below the palm
        b = body
        while b not in palm_set and b != 0:
            chain.append(b)
            b = int(model.body_parentid[b])
        where = f"keypoints[{i}].frame"
        if not chain:
            result.problems.append(ConfigError(file, where, f"{kp.frame!r} is fixed to the palm: no joint moves it"))
            continue
        finger = _subtree(model, chain[-1])
        if not any(body_geoms.get(x) for x in finger):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, chain[-1])
            result.problems.append(ConfigError(file, where, f"the finger of {kp.frame!r} (from body {name!r}) has no "
                                               "collision geometry: it can neither touch the object nor be kept "
                                               "from the other fingers"))
        joints = [j for x in chain for j in range(model.njnt) if model.jnt_bodyid[j] == x
                  and int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))]
        if joints:
            last = joints[0]  # the chain runs tip first: the joint nearest the tip
            anchor, axis = data.xanchor[last], data.xaxis[last]
            offset = positions[i] - anchor
            off_axis = np.linalg.norm(offset - axis * (offset @ axis))
            if model.jnt_type[last] == mujoco.mjtJoint.mjJNT_HINGE and off_axis < MIN_TIP_BEYOND_JOINT_M:
                jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, last)
                result.problems.append(ConfigError(file, where, f"{kp.frame!r} lies on the axis of joint {jname!r} "
                                                   f"({off_axis * 1e3:.1f} mm from it): a fingertip keypoint must be "
                                                   "the tip, beyond the finger's last joint"))


def _mimic_range_warnings(model: mujoco.MjModel) -> list[str]:
    """A mimic joint whose range holds less than half of its leader's range mapped through the coupling pins the
    leader (the IK keeps both inside their ranges)."""
    out = []
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or model.eq_obj2id[e] < 0:
            continue
        j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
        if not (model.jnt_limited[j1] and model.jnt_limited[j2]):
            continue
        c0, c1 = model.eq_data[e, :2]
        lo, hi = sorted(c0 + c1 * model.jnt_range[j2])
        overlap = max(0.0, min(hi, model.jnt_range[j1, 1]) - max(lo, model.jnt_range[j1, 0]))
        if hi - lo > 1e-9 and overlap < 0.5 * (hi - lo):
            name1 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j1)
            name2 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j2)
            out.append(f"mimic joint {name1!r}: its range {model.jnt_range[j1].round(3).tolist()} holds "
                       f"{100 * overlap / (hi - lo):.0f} % of {name2!r}'s range through the coupling: {name2!r} can "
                       "hardly move (an inconsistent URDF?)")
    return out


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    out = [root]
    for b in range(root + 1, model.nbody):
        if model.body_parentid[b] in out:
            out.append(b)
    return out

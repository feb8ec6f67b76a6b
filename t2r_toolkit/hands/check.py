"""Resolve every name of a hand file against its model, and sanity-check its kinematics.

Each problem is a `ConfigError` printed as ``FILE: FIELD: message`` with the valid names,
e.g. ``leap_right.toml: tactile_regions.index_tip.geoms[0]: no geom 'if_tip' in the model;
did you mean: index_tip_pad (geoms on body 'fingertip': fingertip_0, ..., index_tip_pad)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from t2r_toolkit.errors import ConfigError, ConfigErrors, T2RError, did_you_mean
from t2r_toolkit.hands.spec import HandSpec

MAX_HAND_EXTENT = 0.5
"""[m] no keypoint of a hand should be further than this from its base body."""
MOVABLE_JOINTS = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)


def _names(items) -> list[str]:
    return [x.name for x in items if x.name]


def resolve_names(spec: HandSpec, mj: mujoco.MjSpec) -> list[ConfigError]:
    """Every name in the hand file that the (uncompiled) model lacks, as field-path errors."""
    file = spec.file.name
    joints = [j.name for j in mj.joints if j.name and j.type in MOVABLE_JOINTS]
    bodies = _names(mj.bodies)
    sites = _names(mj.sites)
    geoms = _names(mj.geoms)
    problems: list[ConfigError] = []

    def missing(field_: str, kind: str, name: str, valid: list[str], hint: str = "") -> None:
        problems.append(ConfigError(file, field_, f"no {kind} {name!r} in the model; "
                                    f"{hint or 'valid: ' + did_you_mean(name, valid)}"))

    for i, name in enumerate(spec.joints):
        if name not in joints:
            missing(f"joints[{i}]", "joint", name, joints)
    for name in spec.actuators.joints:
        if name not in spec.joints:
            missing(f"actuators.joints.{name}", "joint", name, spec.joints)
    for name in spec.residual_limits.joints:
        if name not in spec.joints:
            missing(f"residual_limits.joints.{name}", "joint", name, spec.joints)
    if spec.base.body not in bodies:
        missing("base.body", "body", spec.base.body, bodies)
    for i, kp in enumerate(spec.keypoints):
        valid = sites if kp.type == "site" else bodies
        if kp.frame not in valid:
            missing(f"keypoints[{i}].frame", kp.type, kp.frame, valid)
    for region, cfg in spec.tactile_regions.items():
        for k, geom in enumerate(cfg.geoms):
            if geom not in geoms:
                missing(f"tactile_regions.{region}.geoms[{k}]", "geom", geom, geoms, _geom_hint(mj, geom, geoms))
    humans = [r.human for r in spec.tactile_regions.values()]
    for region, cfg in spec.tactile_regions.items():
        if humans.count(cfg.human) > 1:
            problems.append(ConfigError(file, f"tactile_regions.{region}.human",
                                        f"human region {cfg.human!r} is paired with more than one robot region"))
    unlisted = [j for j in joints if j not in spec.joints and j not in _coupled_joints(mj)]
    if unlisted:
        problems.append(ConfigError(file, "joints", f"model joints not listed and not coupled by an equality "
                                    f"constraint: {', '.join(unlisted)}; list them in joints"))
    return problems


def _coupled_joints(mj: mujoco.MjSpec) -> set[str]:
    """Joints driven by a joint equality (URDF mimic joints become these)."""
    return {eq.name1 for eq in mj.equalities if eq.type == mujoco.mjtEq.mjEQ_JOINT}


def _geom_hint(mj: mujoco.MjSpec, name: str, geoms: list[str]) -> str:
    import difflib

    close = difflib.get_close_matches(name, geoms, n=1, cutoff=0.4)
    if not close:
        return "valid: " + did_you_mean(name, geoms)
    body = mj.geom(close[0]).parent
    on_body = [g.name for g in body.geoms if g.name]
    return f"did you mean {close[0]!r}? geoms on body {body.name!r}: {', '.join(on_body)}"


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
    """Compile the hand, resolve every name and check its forward kinematics.

    FK sanity: at the zero pose and at ``samples`` random poses within the limits, every
    keypoint frame is finite, within `MAX_HAND_EXTENT` of the base body, and moves when
    the joints move (each declared keypoint is driven by some joint).
    """
    from t2r_toolkit.hands.model import build_hand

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
    model, data = hand.model, mujoco.MjData(hand.model)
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
    mujoco.mj_forward(model, data)
    result.facts = {
        "dof": hand.dof,
        "regions": hand.region_names,
        "bodies": model.nbody - 1,
        "geoms": model.ngeom,
        "mimic_joints": hand.report.mimic_joints,
        "added_sites": hand.report.added_sites,
        "dropped_geoms": hand.report.dropped_geoms,
    }
    return result

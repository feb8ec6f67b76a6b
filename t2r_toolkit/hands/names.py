"""Resolve every name of a hand file against its (uncompiled) model.

Each problem is a `ConfigError` printed as ``FILE: FIELD: message`` with the valid names,
e.g. ``leap_right.toml: tactile_regions.index_tip.geoms[0]: no geom 'if_tip' in the model;
did you mean 'index_tip_pad'? geoms on body 'fingertip': fingertip_0, ..., index_tip_pad``.
Used by the model builder (`t2r_toolkit.hands.model`) before it adds anything to the model.
"""

from __future__ import annotations

import mujoco

from t2r_toolkit.errors import ConfigError, did_you_mean
from t2r_toolkit.hands.spec import HandSpec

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

"""Build a hand's MuJoCo model from its hand file, through `mujoco.MjSpec`.

`hand_mjspec(spec)` loads the MJCF or URDF, gives URDF fingertip frames back as sites,
handles missing collision meshes, adds one position actuator per joint of the hand
file and one contact sensor per tactile-region geom, and optionally mounts the hand on a
6-DoF floating base (as an arm would carry it). `build_hand(spec)` compiles it and binds
the names to indices in a `HandModel`, the runtime object every later stage uses.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from t2r_toolkit.errors import ConfigError, ConfigErrors, T2RError
from t2r_toolkit.hands.mjcf import check_mjcf_files
from t2r_toolkit.hands.names import resolve_names
from t2r_toolkit.hands.primitives import GeomFit, capsule_collisions
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.hands.urdf import prepare_urdf

log = logging.getLogger(__name__)

BaseMode = Literal["fixed", "floating"]
BASE_JOINTS = ("base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz")
"""Floating-base joints: slides along the root's x, y, z, then hinges about x, y, z (intrinsic XYZ)."""
REGION_SENSOR_PREFIX = "t2r_region_"
CONTACT_DATA = 1 | 2  # mjtConDataField bits: found (1) + force (2): 4 values per sensor
CONTACT_REDUCE_NETFORCE = 3


@dataclass
class BuildReport:
    """What the builder changed or noticed while building (shown by ``t2r hands check``)."""

    warnings: list[str] = field(default_factory=list)
    added_sites: list[str] = field(default_factory=list)
    dropped_geoms: list[str] = field(default_factory=list)
    mimic_joints: dict[str, str] = field(default_factory=dict)
    """mimic joint -> leader joint (kept as MuJoCo joint equality constraints)."""
    collision_fits: list[GeomFit] = field(default_factory=list)
    """With ``collision.geoms = "capsules"``: each fitted geom, its primitive and surface deviation."""


def _warn(report: BuildReport, message: str) -> None:
    report.warnings.append(message)
    log.warning(message)


def _fail(spec: HandSpec, field_: str, message: str) -> ConfigError:
    return ConfigError(spec.file.name, field_, message)


def load_model_spec(spec: HandSpec, report: BuildReport) -> mujoco.MjSpec:
    """The hand's model file as an MjSpec, without any toolkit additions."""
    path = spec.contained(spec.model_path, "model", "model file")
    if not path.is_file():
        raise _fail(spec, "model", f"model file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        return _load_urdf(spec, path, report)
    if suffix == ".xml":
        check_mjcf_files(spec, path)  # well-formed, and every file it reads inside the hand's folder
        try:
            mj = mujoco.MjSpec.from_file(str(path))
        except ValueError as exc:
            raise _fail(spec, "model", f"MuJoCo cannot read {path.name}: {_first_line(exc)}") from None
        _check_mjcf_meshes(spec, mj, path, report)
        return mj
    raise _fail(spec, "model", f"unsupported model type {path.suffix!r}; expected .xml (MJCF) or .urdf")


def _load_urdf(spec: HandSpec, path: Path, report: BuildReport) -> mujoco.MjSpec:
    drop = spec.collision.drop_missing_meshes
    prepared = prepare_urdf(path, drop_missing_meshes=drop, inside=None if spec.allow_outside else spec.folder)
    if prepared.missing_meshes and not drop:
        names = ", ".join(f"{link}: {mesh}" for link, mesh in prepared.missing_meshes)
        raise _fail(spec, "model", f"{len(prepared.missing_meshes)} collision mesh(es) missing ({names}); "
                    "ship them, or set collision.drop_missing_meshes = true")
    if prepared.missing_meshes:
        links = ", ".join(dict.fromkeys(link for link, _ in prepared.missing_meshes))
        _warn(report, f"{path.name}: {len(prepared.missing_meshes)} collision mesh(es) missing; "
                      f"their geoms were dropped on links: {links}")
    report.dropped_geoms += prepared.dropped
    try:
        mj = mujoco.MjSpec.from_string(prepared.xml)
    except Exception as exc:
        raise _fail(spec, "model", f"MuJoCo cannot read the URDF: {_first_line(exc)}") from None
    mj.modelfiledir = str(path.parent)
    # a URDF carries no integrator: use the implicit one, stable with stiff position actuators
    mj.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Fingertip frames are massless leaf links on fixed joints: make each a site of the same name
    # on its parent (dropping the empty body); links that carry geoms keep their body and get a site too.
    for link in prepared.frame_links:
        body = mj.body(link)
        if body is None:
            continue
        parent = body.parent
        is_empty = not body.geoms and not body.bodies and body.mass == 0
        if is_empty and parent is not None and parent.name != "world":
            parent.add_site(name=link, pos=body.pos, quat=body.quat, size=[0.004, 0, 0], group=3)
            mj.delete(body)
        else:
            body.add_site(name=link, size=[0.004, 0, 0], group=3)
        report.added_sites.append(link)
    report.mimic_joints = {j: leader for j, (leader, _, _) in prepared.mimic.items()}
    return mj


def _first_line(exc: Exception) -> str:
    return " ".join(str(exc).split("\n")[:2]).strip()


def _check_mjcf_meshes(spec: HandSpec, mj: mujoco.MjSpec, path: Path, report: BuildReport) -> None:
    meshdir = Path(mj.meshdir) if mj.meshdir else Path()
    base = meshdir if meshdir.is_absolute() else path.parent / meshdir
    missing = [m for m in mj.meshes if m.file and not (base / m.file).is_file()]
    if not missing:
        return
    if not spec.collision.drop_missing_meshes:
        names = ", ".join(m.file for m in missing)
        raise _fail(spec, "model", f"{len(missing)} mesh file(s) missing ({names}); ship them, "
                    "or set collision.drop_missing_meshes = true")
    gone = {m.name for m in missing}
    for geom in list(mj.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH and geom.meshname in gone:
            report.dropped_geoms.append(geom.name)
            mj.delete(geom)
    _warn(report, f"{path.name}: {len(missing)} mesh file(s) missing ({', '.join(m.file for m in missing)}); "
                  f"their geoms were dropped: {', '.join(report.dropped_geoms)}")
    for mesh in missing:
        mj.delete(mesh)


def hand_mjspec(spec: HandSpec, *, base: BaseMode = "fixed", report: BuildReport | None = None,
                exclude_rest_overlaps: bool = False) -> mujoco.MjSpec:
    """The hand as an MjSpec with the toolkit's actuators and region sensors (not compiled).

    ``exclude_rest_overlaps``: exclude from contact the body pairs whose collision geoms overlap at rest (see
    `_exclude_rest_overlaps`): for the physics only (`t2r_toolkit.sim.scene.attach_hand`). The IK's model keeps
    them, as MuJoCo excludes whole bodies: its avoidance would no longer see a pair of those bodies' geoms that is
    apart at rest (it ignores the touching geom pairs itself).

    Raises `ConfigErrors` listing every name of the hand file that the model does not have.
    """
    report = report if report is not None else BuildReport()
    mj = load_model_spec(spec, report)
    problems = resolve_names(spec, mj)
    if problems:
        raise problems[0] if len(problems) == 1 else ConfigErrors(problems)
    if spec.collision.geoms == "capsules":  # before the rest-pose excludes: they depend on the geoms
        report.collision_fits = capsule_collisions(mj, spec.collision.tolerance)
    if base == "floating":
        _add_floating_base(spec, mj)
    else:
        _exclude_welded_parents(mj)
    _add_actuators(spec, mj)
    _stiffen_couplings(spec, mj)
    _hard_joint_limits(spec, mj)
    _add_region_sensors(spec, mj)
    if exclude_rest_overlaps:
        _exclude_rest_overlaps(mj)
    return mj


def _exclude_rest_overlaps(mj: mujoco.MjSpec) -> None:
    """Exclude from contact every body pair whose collision geoms overlap in the rest pose (the joints at 0,
    clipped into their ranges).

    Such overlaps are the model's design (boxes fitted to neighbouring parts, a palm pad over the thumb's base): the
    IK ignores them (`t2r_toolkit.reference.ik`, the pairs that touch at rest). Left in the physics, the two bodies
    push each other apart at every step and hold a finger off its target: the dexi-rs LEAP URDF's thumb pressed its
    scaffolded palm pad with 5 N through a whole replay and rarely lifted the cube. MuJoCo excludes whole bodies,
    so the IK (which ignores geom pairs, on a model without these excludes) stays the stricter of the two."""
    model = mj.copy().compile()
    data = mujoco.MjData(model)
    for j in range(model.njnt):
        if model.jnt_limited[j] and int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            data.qpos[model.jnt_qposadr[j]] = np.clip(0.0, *model.jnt_range[j])
    for e in range(model.neq):  # mimic joints on their coupling, as the IK's rest pose
        a, b = model.eq_obj1id[e], model.eq_obj2id[e]
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and b >= 0:
            data.qpos[model.jnt_qposadr[a]] = np.polyval(model.eq_data[e, 4::-1], data.qpos[model.jnt_qposadr[b]])
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    existing = {frozenset((e.bodyname1, e.bodyname2)) for e in mj.excludes}
    for c in range(data.ncon):
        if data.contact.dist[c] >= 0:
            continue
        b1, b2 = (model.body(int(model.geom_bodyid[g])).name for g in data.contact.geom[c])
        if frozenset((b1, b2)) not in existing:
            existing.add(frozenset((b1, b2)))
            mj.add_exclude(bodyname1=b1, bodyname2=b2)


def _add_floating_base(spec: HandSpec, mj: mujoco.MjSpec) -> None:
    roots = list(mj.worldbody.bodies)
    if len(roots) != 1:
        raise _fail(spec, "model", f"a floating base needs one root body, the model has {len(roots)}")
    root = roots[0]
    if root.joints:
        raise _fail(spec, "model", f"root body {root.name!r} already has joints; cannot add a floating base")
    axes = np.eye(3)
    for name, axis in zip(BASE_JOINTS[:3], axes):
        root.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, range=[-2.0, 2.0], damping=5.0)
    for name, axis in zip(BASE_JOINTS[3:], axes):
        root.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis, range=[-2 * np.pi, 2 * np.pi],
                       damping=0.5)
    # the arm carries the hand's weight
    stack = [root]
    while stack:
        body = stack.pop()
        body.gravcomp = 1.0
        stack.extend(body.bodies)
    for name in BASE_JOINTS:
        kp = spec.base.position_kp if name in BASE_JOINTS[:3] else spec.base.rotation_kp
        act = mj.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=2 * np.sqrt(kp) * 0.3)


def _exclude_welded_parents(mj: mujoco.MjSpec) -> None:
    """With the hand welded to the world, MuJoCo no longer filters contacts between the welded bodies and their
    jointed children (it does when the root moves), so overlapping palm and finger-base boxes would collide."""
    existing = {frozenset((e.bodyname1, e.bodyname2)) for e in mj.excludes}
    stack = list(mj.worldbody.bodies)
    while stack:
        body = stack.pop()
        if body.joints:
            continue  # from here on the hand moves and parent filtering applies
        for child in body.bodies:
            if child.joints and frozenset((body.name, child.name)) not in existing:
                mj.add_exclude(bodyname1=body.name, bodyname2=child.name)
            stack.append(child)


def _add_actuators(spec: HandSpec, mj: mujoco.MjSpec) -> None:
    cfg = spec.actuators
    if cfg.from_model:
        return
    existing = [a for a in mj.actuators if a.target in set(spec.joints)]
    if existing:
        raise _fail(spec, "actuators.from_model", f"the model already actuates {', '.join(a.target for a in existing)}; "
                    "set actuators.from_model = true to use its actuators")
    for name in spec.joints:
        override = cfg.joints.get(name)
        kp = (override.kp if override and override.kp else None) or cfg.kp
        kv = override.kv if override and override.kv is not None else cfg.kv
        limit = (override.force_limit if override and override.force_limit else None) or cfg.force_limit
        joint = mj.joint(name)
        if cfg.armature is not None:
            joint.armature = cfg.armature
        act = mj.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=kv)
        act.ctrlrange = joint.range
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        if limit is not None:
            act.forcerange = [-limit, limit]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE


MIMIC_SOLREF = (0.005, 1.0)
"""Time constant [s] and damping ratio of the joint equalities that couple mimic joints: stiffer than MuJoCo's
default (0.02 s), so that a light mimic link pressed by a contact stays on its coupling (and inside its range)."""


def _stiffen_couplings(spec: HandSpec, mj: mujoco.MjSpec) -> None:
    """Mimic joints get the actuated joints' armature and stiff couplings (URDF mimic -> joint equality)."""
    for eq in mj.equalities:
        if eq.type != mujoco.mjtEq.mjEQ_JOINT:
            continue
        eq.solref = list(MIMIC_SOLREF)
        joint = mj.joint(eq.name1)
        if joint is not None and spec.actuators.armature is not None and not spec.actuators.from_model:
            joint.armature = spec.actuators.armature


LIMIT_SOLREF = (0.005, 1.0)
LIMIT_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
"""Time constant [s], damping ratio and impedance of the hand joints' range limits: a real hand's range is a hard
stop, and MuJoCo's default limit (0.02 s, impedance 0.9-0.95) lets a contact push a light finger link past it (an
Allegro finger pressed by the held object went 0.05-0.10 rad past its range, a safety stop; with these 0.03-0.04).
The time constant is at MuJoCo's stable minimum for the 2 ms step (2 steps); a longer step clamps it there."""


def _mujoco_default_limit() -> tuple[list[float], list[float]]:
    """MuJoCo's own limit softness (solref, solimp), as a joint that sets none has it."""
    spec = mujoco.MjSpec()  # held while the joint is read: the joint lives in it
    joint = spec.worldbody.add_body().add_joint()
    return joint.solref_limit.tolist(), joint.solimp_limit.tolist()


_DEFAULT_LIMIT = _mujoco_default_limit()


def _hard_joint_limits(spec: HandSpec, mj: mujoco.MjSpec) -> None:
    """The hand's limited joints stop hard at their range (`LIMIT_SOLREF`), unless the model sets its own."""
    for name in spec.joints:
        joint = mj.joint(name)
        if (joint.solref_limit.tolist(), joint.solimp_limit.tolist()) == _DEFAULT_LIMIT:
            joint.solref_limit, joint.solimp_limit = list(LIMIT_SOLREF), list(LIMIT_SOLIMP)


def _add_region_sensors(spec: HandSpec, mj: mujoco.MjSpec) -> None:
    for region, cfg in spec.tactile_regions.items():
        for k, geom in enumerate(cfg.geoms):
            name = REGION_SENSOR_PREFIX + region + ("" if len(cfg.geoms) == 1 else f"_{k}")
            sensor = mj.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT,
                                   objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=geom)
            sensor.intprm[:3] = [CONTACT_DATA, CONTACT_REDUCE_NETFORCE, 1]


class HandModel:
    """A compiled hand (alone or inside a scene) with its names bound to MuJoCo indices.

    ``prefix`` is the name prefix the hand got when it was attached into a scene.
    Shapes: ``q`` is ``(dof,)`` [rad] in the hand file's joint order; region forces ``(K,)`` [N]
    in the hand file's region order.
    """

    def __init__(self, spec: HandSpec, model: mujoco.MjModel, *, prefix: str = "", report: BuildReport | None = None):
        self.spec = spec
        self.model = model
        self.prefix = prefix
        self.report = report or BuildReport()

        def jid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + name)
            if i < 0:
                raise T2RError(f"joint {prefix + name!r} of hand {spec.name!r} is not in the compiled model")
            return i

        self.joint_ids = np.array([jid(n) for n in spec.joints])
        self.qpos_adr = model.jnt_qposadr[self.joint_ids].copy()
        self.dof_adr = model.jnt_dofadr[self.joint_ids].copy()
        self.lower = model.jnt_range[self.joint_ids, 0].copy()
        self.upper = model.jnt_range[self.joint_ids, 1].copy()
        self.floating = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + BASE_JOINTS[0]) >= 0
        base_ids = [jid(n) for n in BASE_JOINTS] if self.floating else []
        self.base_qpos_adr = model.jnt_qposadr[base_ids].astype(int) if base_ids else np.zeros(0, int)
        self.actuator_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{prefix}act_{n}")
                                      for n in [*spec.joints, *(BASE_JOINTS if self.floating else ())]])
        self.base_body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + spec.base.body)
        self.region_names = list(spec.tactile_regions)
        rows, owner = [], []
        for r, (region, cfg) in enumerate(spec.tactile_regions.items()):
            names = [REGION_SENSOR_PREFIX + region + ("" if len(cfg.geoms) == 1 else f"_{k}") for k in range(len(cfg.geoms))]
            ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, prefix + n) for n in names]
            # the net force vector (3 values after "found") of each sensor of this region
            rows += [model.sensor_adr[i] + 1 + np.arange(3) for i in ids if i >= 0]
            owner += [r for i in ids if i >= 0]
        self._sensor_rows = np.array(rows, int).reshape(-1, 3)
        """(S, 3) the sensordata rows of every region sensor's net force vector."""
        self._sensor_region = np.zeros((len(self.region_names), len(rows)))
        """(K, S) 1 where sensor s belongs to region k: a region's force is the sum of its sensors' vectors."""
        self._sensor_region[owner, np.arange(len(rows))] = 1.0
        self.keypoint_ids = [self._frame_id(kp.frame, kp.type) for kp in spec.keypoints]

    def _frame_id(self, name: str, kind: str) -> int:
        obj = mujoco.mjtObj.mjOBJ_SITE if kind == "site" else mujoco.mjtObj.mjOBJ_BODY
        return mujoco.mj_name2id(self.model, obj, self.prefix + name)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def dof(self) -> int:
        return len(self.joint_ids)

    def set_q(self, data: mujoco.MjData, q: np.ndarray) -> None:
        """Write joint angles ``q (dof,)`` [rad] into ``data.qpos``."""
        data.qpos[self.qpos_adr] = q

    def get_q(self, data: mujoco.MjData) -> np.ndarray:
        return data.qpos[self.qpos_adr].copy()

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)

    def region_forces(self, data: mujoco.MjData | np.ndarray) -> np.ndarray:
        """Magnitude of the net contact force on each tactile region [N], ``(K,)`` (or ``(N, K)`` for batched sensordata)."""
        sensordata = data.sensordata if isinstance(data, mujoco.MjData) else np.asarray(data)
        if not len(self._sensor_rows):  # a hand without tactile regions (`t2r hands check` fails it) feels nothing
            return np.zeros((*sensordata.shape[:-1], len(self.region_names)))
        vectors = sensordata[..., self._sensor_rows]  # (..., S, 3)
        per_region = np.matmul(self._sensor_region, vectors)  # (..., K, 3): each region's summed vector
        return np.sqrt((per_region ** 2).sum(axis=-1))

    def keypoint_positions(self, data: mujoco.MjData) -> np.ndarray:
        """World positions of the hand file's keypoint frames, ``(len(keypoints), 3)`` [m]."""
        rows = []
        for kp, i in zip(self.spec.keypoints, self.keypoint_ids):
            rows.append(data.site_xpos[i] if kp.type == "site" else data.xpos[i])
        return np.array(rows).reshape(-1, 3)

    def __repr__(self) -> str:
        return (f"HandModel({self.spec.name!r}, dof={self.dof}, regions={self.region_names}, "
                f"floating={self.floating}, nbody={self.model.nbody}, ngeom={self.model.ngeom})")


def build_hand(spec: HandSpec, *, base: BaseMode = "fixed") -> HandModel:
    """Compile the hand alone (world = its base frame) and bind its names."""
    report = BuildReport()
    mj = hand_mjspec(spec, base=base, report=report)
    try:
        model = mj.compile()
    except Exception as exc:
        raise _fail(spec, "model", f"MuJoCo cannot compile the model: {_first_line(exc)}") from None
    return HandModel(spec, model, report=report)

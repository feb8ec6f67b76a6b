"""``t2r hands new``: a hand plugin package from a bare URDF, usable by every stage without edits.

The URDF is read with yourdfpy; what the hand file needs is derived from the model
(`t2r_toolkit.hands.derive`): fingers, thumb, fingertips, palm frame, mount and scale. The package
gets a copy of the URDF in which

- meshes that exist are copied into ``meshes/`` (paths relative, materials kept);
- every link of a finger or the palm that has no usable collision (none, a missing mesh, a format
  MuJoCo cannot read) gets a box fitted to its visual mesh, or laid along its bone;
- a fingertip that is not a link of its own gets a fixed tip link at the far end of the distal
  link's geometry (MuJoCo turns it into a site);
- four thin palm pads are added on the palmar face (tactile regions P1-P4);
- every collision is named, so that the hand file can name it.

The hand file lists the actuated joints (mimic joints are coupled by the model), the mount and
scale, one keypoint per fingertip (and the distal joints, lightly weighted), one tactile region per
fingertip and palm pad. `ScaffoldResult.notes` says what was guessed and how sure it is.
"""

from __future__ import annotations

import copy
import re
import shlex
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import yourdfpy

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.derive import HUMAN_REGION, Derived, Tree, derive
from t2r_toolkit.hands.package import hand_toml, init_py, pyproject
from t2r_toolkit.hands.shapes import PAD_THICKNESS_M, Box, bone_box, fit_box, geom_points, mesh_points
from t2r_toolkit.hands.urdf import MOVABLE, prepare_urdf, read_urdf, resolve_mesh, write_urdf

MUJOCO_MESHES = (".stl", ".obj", ".msh")
PALM_PADS = (("palm_1", "P1", "finger side, thumb side"), ("palm_2", "P2", "finger side, little-finger side"),
             ("palm_3", "P3", "wrist side, thumb side"), ("palm_4", "P4", "wrist side, little-finger side"))


@dataclass
class ScaffoldResult:
    package_dir: Path
    hand_file: Path
    joints: list[str]
    mimic: list[str]
    tips: dict[str, str]
    """fingertip frame -> finger name."""
    regions: dict[str, list[str]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    """What was guessed, from what, and how sure."""
    warnings: list[str] = field(default_factory=list)

    @property
    def install_command(self) -> str:
        path = str(self.package_dir)
        return "pip install " + shlex.quote(path if Path(path).is_absolute() else f"./{path}")


def _human_rest_keypoints(side: str) -> np.ndarray:
    """The simulated human hand's rest keypoints in its operator frame, (21, 3) [m]."""
    from t2r_toolkit.synth.human.hand import build_human_hand

    model, human = build_human_hand(side=side)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return human.keypoints_operator(data)


def scaffold_hand(name: str, urdf_path: Path, out: Path, *, side: str | None = None, force: bool = False) -> ScaffoldResult:
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise T2RError(f"hand name {name!r} must be lower_snake_case (letters, digits, _)")
    if out.exists() and any(out.iterdir()) and not force:
        raise T2RError(f"--out: {out} exists and is not empty; use --force to overwrite")
    side = side or ("left" if "left" in name or "left" in urdf_path.stem.lower() else "right")
    if side not in ("left", "right"):
        raise T2RError(f"--side must be 'left' or 'right', got {side!r}")
    urdf = read_urdf(urdf_path)
    robot = copy.deepcopy(urdf.robot)
    actuated = [j.name for j in robot.joints if j.type in MOVABLE and j.mimic is None]
    mimic = [j.name for j in robot.joints if j.mimic is not None]
    if not actuated:
        raise T2RError(f"{urdf_path.name}: no movable joints (revolute, continuous, prismatic) found")

    notes_urdf = _fix_mimic_ranges(robot)
    package = f"t2r_{name}"
    pkg_dir = out / package
    pkg_dir.mkdir(parents=True, exist_ok=True)
    warnings: list[str] = []
    visual_points, usable = _copy_meshes(robot, urdf_path.parent, pkg_dir, warnings)
    _fit_visual_boxes(robot, visual_points, usable)
    _name_collisions(robot)

    model, data = _compile(robot, pkg_dir)
    points = _world_points(robot, model, data, visual_points)
    derived = derive(robot, model, points, side=side, human_keypoints=_human_rest_keypoints(side))
    notes = [*notes_urdf, *derived.notes]
    tree = Tree.of(robot)
    _bone_collisions(robot, tree, model, data, derived, usable, notes)
    pads = _palm_pads(robot, model, data, derived, points, notes)
    tips = _tip_links(robot, model, data, derived, notes)
    _name_collisions(robot)

    urdf_name = f"{name}.urdf"
    (pkg_dir / urdf_name).write_text(write_urdf(robot))
    regions = _regions(robot, tree, derived, pads)
    hand_file = pkg_dir / f"{name}.toml"
    hand_file.write_text(hand_toml(name, side, urdf_name, actuated, derived, tips, regions, notes, model))
    (pkg_dir / "__init__.py").write_text(init_py(name))
    (out / "pyproject.toml").write_text(pyproject(name, package))
    return ScaffoldResult(out, hand_file, actuated, mimic, {frame: finger for frame, (finger, _) in tips.items()},
                          {r: g for r, (g, _, _) in regions.items()}, notes, warnings)


def _fix_mimic_ranges(robot) -> list[str]:
    """A mimic joint whose range holds less than half of its leader's range mapped through the coupling (public
    URDFs mirror a left hand's ranges and forget the multiplier's sign) pins its leader: give it the mapped range."""
    joints = {j.name: j for j in robot.joints}
    notes = []
    for j in robot.joints:
        leader = joints.get(j.mimic.joint) if j.mimic is not None else None
        if leader is None or j.limit is None or leader.limit is None or leader.limit.lower is None \
                or j.limit.lower is None:
            continue
        m = 1.0 if j.mimic.multiplier is None else float(j.mimic.multiplier)
        o = float(j.mimic.offset or 0.0)
        lo, hi = sorted((m * leader.limit.lower + o, m * leader.limit.upper + o))
        overlap = max(0.0, min(hi, j.limit.upper) - max(lo, j.limit.lower))
        if hi - lo > 1e-9 and overlap < 0.5 * (hi - lo):
            notes.append(f"mimic joint {j.name!r}: its range [{j.limit.lower:+.3f}, {j.limit.upper:+.3f}] contradicts "
                         f"its coupling to {leader.name!r} (which maps to [{lo:+.3f}, {hi:+.3f}]); set to the mapped "
                         "range (sure: the URDF is inconsistent)")
            j.limit.lower, j.limit.upper = lo, hi
    return notes


def _copy_meshes(robot, urdf_dir: Path, pkg_dir: Path, warnings: list[str]):
    """Copy the meshes that exist; rewrite their paths; drop unusable collisions. Returns (visual points per link
    in the link frame, whether each link keeps a usable collision)."""
    copied: dict[Path, str] = {}
    missing: list[str] = []

    def copy_mesh(source: Path) -> str:
        if source not in copied:
            target = f"meshes/{len(copied):03d}_{source.name}"
            (pkg_dir / "meshes").mkdir(exist_ok=True)
            shutil.copyfile(source, pkg_dir / target)
            mtl = source.with_suffix(".mtl")
            if mtl.is_file():
                shutil.copyfile(mtl, pkg_dir / "meshes" / mtl.name)
            copied[source] = target
        return copied[source]

    visual_points: dict[str, np.ndarray] = {}
    usable: dict[str, bool] = {}
    for link in robot.links:
        pts = []
        for visual in link.visuals:
            mesh = visual.geometry.mesh if visual.geometry is not None else None
            if mesh is None:
                continue
            source = resolve_mesh(mesh.filename, urdf_dir)
            if source is None:
                missing.append(mesh.filename)
                continue
            mesh.filename = copy_mesh(source)
            p = mesh_points(source, visual.origin, mesh.scale)
            if p is not None:
                pts.append(p)
        if pts:
            visual_points[link.name] = np.concatenate(pts)
        kept = []
        for col in link.collisions:
            mesh = col.geometry.mesh if col.geometry is not None else None
            if mesh is None:
                kept.append(col)
                continue
            source = resolve_mesh(mesh.filename, urdf_dir)
            if source is None:
                missing.append(mesh.filename)
                continue
            if source.suffix.lower() not in MUJOCO_MESHES:
                p = mesh_points(source, col.origin, mesh.scale)
                if p is not None:  # a format MuJoCo cannot read: its box
                    kept.append(_collision(col.name or link.name, fit_box(p, "collision mesh")))
                continue
            mesh.filename = copy_mesh(source)
            kept.append(col)
        link.collisions = kept
        usable[link.name] = bool(kept)
    if missing:
        warnings.append(f"{len(set(missing))} mesh file(s) named by the URDF are not on disk; the links they shaped got "
                        "boxes (fitted to the visual mesh, or along the bone)")
    return visual_points, usable


def _fit_visual_boxes(robot, visual_points: dict[str, np.ndarray], usable: dict[str, bool]) -> None:
    """One box per rigid part: the visual points of a link and of every link fixed below it that has no usable
    collision, fitted together on the part's top link (a finger phalanx drawn as a motor, a bracket and a cover is
    one box, not three overlapping ones that jam the finger)."""
    joints = {j.child: j for j in robot.joints}
    links = {link.name: link for link in robot.links}
    owner_of: dict[str, tuple[str, np.ndarray]] = {}
    for name in links:
        T, top = np.eye(4), name
        while top in joints and joints[top].type == "fixed" and not usable[joints[top].parent]:
            T = (np.eye(4) if joints[top].origin is None else np.asarray(joints[top].origin, float)) @ T
            top = joints[top].parent
        owner_of[name] = (top, T)
    parts: dict[str, list[np.ndarray]] = {}
    for name, pts in visual_points.items():
        if usable[name]:
            continue
        top, T = owner_of[name]
        parts.setdefault(top, []).append(pts @ T[:3, :3].T + T[:3, 3])
    for top, pts in parts.items():
        links[top].collisions = [_collision(top, fit_box(np.concatenate(pts), "visual mesh"))]
        usable[top] = True


def _collision(name: str, box: Box) -> yourdfpy.Collision:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = box.R, box.centre
    return yourdfpy.Collision(name=name, origin=T, geometry=yourdfpy.Geometry(box=yourdfpy.Box(size=box.extents)))


def _name_collisions(robot) -> None:
    """Name every unnamed collision ``{link}`` or ``{link}_{k}``; names stay unique."""
    used = {c.name for link in robot.links for c in link.collisions if c.name}
    for link in robot.links:
        for k, col in enumerate(link.collisions):
            if col.name:
                continue
            name = link.name if len(link.collisions) == 1 else f"{link.name}_{k}"
            while name in used:
                name += "_"
            col.name = name
            used.add(name)


def _compile(robot, pkg_dir: Path) -> tuple[mujoco.MjModel, mujoco.MjData]:
    path = pkg_dir / ".scaffold.urdf"
    path.write_text(write_urdf(robot))
    try:
        model = mujoco.MjSpec.from_string(prepare_urdf(path, drop_missing_meshes=True).xml).compile()
    finally:
        path.unlink()
    data = mujoco.MjData(model)
    for j in range(model.njnt):
        if model.jnt_limited[j] and int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            data.qpos[model.jnt_qposadr[j]] = np.clip(0.0, *model.jnt_range[j])
    mujoco.mj_kinematics(model, data)
    return model, data


def _pose(model, data, link: str) -> np.ndarray:
    T = np.eye(4)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
    if b >= 0:
        T[:3, :3], T[:3, 3] = data.xmat[b].reshape(3, 3), data.xpos[b]
    return T


def _world_points(robot, model, data, visual_points) -> dict[str, np.ndarray]:
    out: dict[str, list[np.ndarray]] = {}
    for link, pts in visual_points.items():
        T = _pose(model, data, link)
        out.setdefault(link, []).append(pts @ T[:3, :3].T + T[:3, 3])
    for g in range(model.ngeom):
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g])
        if body:
            out.setdefault(body, []).append(geom_points(model, data, g))
    return {k: np.concatenate(v) for k, v in out.items()}


def _to_link(model, data, link: str, p_world: np.ndarray) -> np.ndarray:
    T = _pose(model, data, link)
    return T[:3, :3].T @ (p_world - T[:3, 3])


def _bone_collisions(robot, tree, model, data, derived: Derived, usable, notes) -> None:
    """A box along the bone of every finger link (and the palm) that still has no collision."""
    links = {link.name: link for link in robot.links}
    added = []
    x_world = derived.R_world_palm[:, 0]
    for finger in derived.fingers:
        chain = finger.links
        for k, name in enumerate(chain):
            if usable.get(name) or any(usable.get(x) for x in tree.fixed_group(name) if x != name and x in chain):
                continue
            start = _pose(model, data, name)[:3, 3]
            end = _pose(model, data, chain[k + 1])[:3, 3] if k + 1 < len(chain) else finger.tip_point
            if np.linalg.norm(end - start) < 0.005:
                continue
            R = _pose(model, data, name)[:3, :3]
            box = bone_box(R.T @ (start - start), R.T @ (end - start), R.T @ x_world, "bone")
            links[name].collisions = [_collision(name, box)]
            usable[name] = True
            added.append(name)
    if not any(usable.get(x) for x in derived.palm_links):
        bases = np.array([f.base_point for f in derived.fingers if f.name != "thumb"] or
                         [f.base_point for f in derived.fingers])
        R = _pose(model, data, derived.base)[:3, :3]
        o = _pose(model, data, derived.base)[:3, 3]
        centre_knuckles = bases.mean(axis=0)
        start, end = derived.palm_edge_world, centre_knuckles
        width = max(float(np.ptp(bases @ derived.R_world_palm[:, 1])) + 0.02, 0.04)
        box = bone_box(R.T @ (start - o), R.T @ (end - o), R.T @ x_world, "bone", width=width)
        box = Box(box.centre, box.R, np.array([0.025, width, box.extents[2]]), "palm span")
        links[derived.base].collisions = [_collision(derived.base, box)]
        added.append(derived.base)
    if added:
        notes.append(f"collision boxes along the bones (no usable geometry): {', '.join(added)} (unsure: "
                     "sized from the bone lengths)")


def _palm_pads(robot, model, data, derived: Derived, points, notes) -> list[str]:
    """Four thin boxes on the palmar face between the wrist and the knuckles, 2 x 2 (P1-P4)."""
    R = derived.R_world_palm
    x, y, z = R.T
    non_thumb = [f for f in derived.fingers if f.name != "thumb"] or derived.fingers
    bases = np.array([f.base_point for f in non_thumb])
    palm_pts = np.concatenate([points[p] for p in derived.palm_links if p in points] or [bases])
    y_thumb = y if (next((f for f in derived.fingers if f.name == "thumb"), non_thumb[0]).base_point
                    - bases.mean(axis=0)) @ y >= 0 else -y
    knuckle_z = float((bases @ z).min()) - 0.005
    lo_z = max(float((palm_pts @ z).min()), float(derived.palm_edge_world @ z))
    if knuckle_z - lo_z < 0.02:
        lo_z = knuckle_z - 0.04
    ys = bases @ y_thumb
    lo_y, hi_y = float(ys.min()) - 0.006, float(ys.max()) + 0.006
    if hi_y - lo_y < 0.03:
        mid = 0.5 * (hi_y + lo_y)
        lo_y, hi_y = mid - 0.02, mid + 0.02
    inside = palm_pts[((palm_pts @ z) >= lo_z) & ((palm_pts @ z) <= knuckle_z)]
    surface = float(((inside if len(inside) else palm_pts) @ x).max())  # the outermost palmar surface
    base_T = _pose(model, data, derived.base)
    link = next(link for link in robot.links if link.name == derived.base)
    names = []
    gap = 0.002
    for (region, _, _), (zi, yi) in zip(PALM_PADS, ((1, 1), (1, 0), (0, 1), (0, 0))):
        z0, z1 = (lo_z, 0.5 * (lo_z + knuckle_z)) if zi == 0 else (0.5 * (lo_z + knuckle_z), knuckle_z)
        y0, y1 = (0.5 * (lo_y + hi_y), hi_y) if yi == 1 else (lo_y, 0.5 * (lo_y + hi_y))
        centre = x * (surface + 0.5 * PAD_THICKNESS_M - 0.001) + y_thumb * 0.5 * (y0 + y1) + z * 0.5 * (z0 + z1)
        extents = np.array([PAD_THICKNESS_M, y1 - y0 - gap, z1 - z0 - gap])
        axes = np.column_stack([x, y_thumb, np.cross(x, y_thumb)])
        R_local = base_T[:3, :3].T @ axes
        box = Box(base_T[:3, :3].T @ (centre - base_T[:3, 3]), R_local, extents, "palm pad")
        name = f"t2r_{region}_pad"
        col = _collision(name, box)
        col.name = name
        link.collisions.append(col)
        names.append(name)
    notes.append(f"palm pads: 4 boxes of {1e3 * (hi_y - lo_y) / 2:.0f} x {1e3 * (knuckle_z - lo_z) / 2:.0f} mm on "
                 f"the palmar face of {derived.base!r} (from its geometry: {'sure' if len(inside) else 'unsure'})")
    return names


def _tip_links(robot, model, data, derived: Derived, notes) -> dict[str, tuple[str, str]]:
    """frame -> (finger, source): an existing leaf link at the tip, else a new tip link on the distal link."""
    out = {}
    names = {link.name for link in robot.links}
    for f in derived.fingers:
        if f.tip_link is not None:
            frame = f.tip_link
        else:
            frame = f"{f.distal}_t2r_tip"
            while frame in names:
                frame += "_"
            names.add(frame)
            T = np.eye(4)
            T[:3, 3] = _to_link(model, data, f.distal, f.tip_point)
            robot.links.append(yourdfpy.Link(name=frame))
            robot.joints.append(yourdfpy.Joint(name=f"{frame}_joint", type="fixed", parent=f.distal, child=frame,
                                               origin=T))
        out[frame] = (f.name, f.tip_source)
        others = [c for c in f.tip_candidates if c != frame]
        note = f"{f.name} tip: {frame!r} at {f.tip_source}"
        if others:
            note += f" (other leaf links on the distal link, not used: {', '.join(others)})"
        notes.append(note)
    return out


def _regions(robot, tree: Tree, derived: Derived, pads: list[str]) -> dict[str, tuple[list[str], str, str]]:
    """region -> (geoms, human region, description)."""
    links = {link.name: link for link in robot.links}
    out = {}
    for f in derived.fingers:
        if f.name not in HUMAN_REGION:
            continue
        geoms = [c.name for x in tree.fixed_group(f.distal) for c in links[x].collisions]
        if geoms:
            out[f"{f.name}_tip"] = (geoms, HUMAN_REGION[f.name], f"the {f.name}'s distal link {f.distal!r}")
    for (region, human, description), pad in zip(PALM_PADS, pads):
        out[region] = ([pad], human, description)
    return out

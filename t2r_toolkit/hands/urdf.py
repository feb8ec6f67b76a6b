"""URDF preparation for MuJoCo: resolve meshes, name collisions, remember fixed-link frames.

MuJoCo's URDF import drops visuals, fails on a missing collision mesh and leaves
collisions unnamed. `prepare_urdf` rewrites the URDF text so that it imports cleanly and
predictably: every link stays a body (``fusestatic="false"``) so the hand file can name
any link, mesh paths are absolute, collisions are named ``{link}`` (or ``{link}_{k}``
when a link has several), and missing meshes are reported or dropped.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class PreparedUrdf:
    xml: str
    missing_meshes: list[tuple[str, str]] = field(default_factory=list)
    """(link, mesh filename) of every collision mesh that is not on disk."""
    dropped: list[str] = field(default_factory=list)
    """Collision names removed because their mesh is missing (when asked to drop them)."""
    frame_links: list[str] = field(default_factory=list)
    """Leaf links attached by a fixed joint (fingertip frames): they get a site of the same name."""
    mimic: dict[str, tuple[str, float, float]] = field(default_factory=dict)
    """joint -> (leader joint, multiplier, offset)."""
    joints: dict[str, str] = field(default_factory=dict)
    """joint name -> URDF type."""


def resolve_mesh(filename: str, urdf_dir: Path) -> Path | None:
    """A mesh path as a URDF names it (relative, absolute, ``package://pkg/...``, ``file://``) -> an existing file."""
    name = filename.removeprefix("file://")
    candidates: list[Path] = []
    if name.startswith("package://"):
        rest = name.removeprefix("package://")
        pkg, _, inner = rest.partition("/")
        for base in (urdf_dir, *urdf_dir.parents[:4]):
            candidates += [base / inner, base / pkg / inner]
    else:
        path = Path(name)
        candidates.append(path if path.is_absolute() else urdf_dir / path)
    return next((c.resolve() for c in candidates if c.is_file()), None)


def prepare_urdf(path: Path, *, drop_missing_meshes: bool = False) -> PreparedUrdf:
    root = ET.parse(path).getroot()
    urdf_dir = path.parent
    out = PreparedUrdf(xml="")

    for mj in root.findall("mujoco"):
        root.remove(mj)
    mujoco_el = ET.Element("mujoco")
    # balanceinertia: many public URDFs carry inertias that violate the triangle inequality;
    # boundmass/boundinertia: links without an inertial (kinematic-only URDFs) get a tiny one to be simulable
    ET.SubElement(mujoco_el, "compiler", fusestatic="false", discardvisual="true", strippath="false",
                  balanceinertia="true", boundmass="1e-4", boundinertia="1e-9")
    root.insert(0, mujoco_el)

    for link in root.findall("link"):
        lname = link.get("name", "")
        for visual in link.findall("visual"):
            link.remove(visual)
        collisions = link.findall("collision")
        for k, col in enumerate(collisions):
            if not col.get("name"):
                col.set("name", lname if len(collisions) == 1 else f"{lname}_{k}")
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue
            found = resolve_mesh(mesh.get("filename", ""), urdf_dir)
            if found is not None:
                mesh.set("filename", str(found))
                continue
            out.missing_meshes.append((lname, mesh.get("filename", "")))
            if drop_missing_meshes:
                link.remove(col)
                out.dropped.append(col.get("name"))

    children_of: dict[str, list[str]] = {}
    for joint in root.findall("joint"):
        jname, jtype = joint.get("name", ""), joint.get("type", "")
        out.joints[jname] = jtype
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            children_of.setdefault(parent.get("link", ""), []).append(child.get("link", ""))
        mimic = joint.find("mimic")
        if mimic is not None:
            out.mimic[jname] = (mimic.get("joint", ""), float(mimic.get("multiplier", 1)), float(mimic.get("offset", 0)))
        if jtype == "fixed" and child is not None:
            out.frame_links.append(child.get("link", ""))
    out.frame_links = [link for link in out.frame_links if not children_of.get(link)]
    out.xml = ET.tostring(root, encoding="unicode")
    return out

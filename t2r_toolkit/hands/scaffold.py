"""``t2r hands new``: scaffold a hand plugin package from an existing URDF.

What it does with a real-world URDF: the actuated joints are the movable joints that are
not mimic joints (MuJoCo turns mimic joints into joint equality constraints on import);
fingertip frames are the leaf links whose own branch carries a movable joint; existing
meshes are copied into the package, missing collision meshes are dropped with a warning
(primitive collisions are kept); the hand file is written with the tactile regions left
for the user to fill.
"""

from __future__ import annotations

import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.urdf import resolve_mesh

MOVABLE = {"revolute", "continuous", "prismatic"}
FINGERS = (  # (finger, human MANO tip index, name pattern)
    ("thumb", 4, r"thumb|(^|_)th"),
    ("index", 8, r"index|(^|_)(ff|if)"),
    ("middle", 12, r"middle|(^|_)mf"),
    ("ring", 16, r"ring|(^|_)rf"),
    ("little", 20, r"pinky|little|(^|_)lf"),
)


@dataclass
class ScaffoldResult:
    package_dir: Path
    hand_file: Path
    joints: list[str]
    mimic: list[str]
    tips: dict[str, str]
    """tip link -> finger name (or ``"?"`` when the name did not tell)."""
    warnings: list[str] = field(default_factory=list)


@dataclass
class UrdfTree:
    root: str
    parent: dict[str, tuple[str, str, str]]  # child link -> (parent link, joint name, joint type)
    children: dict[str, list[str]]
    mimic: set[str]

    @classmethod
    def read(cls, urdf: ET.Element) -> UrdfTree:
        parent, children, mimic = {}, {}, set()
        for joint in urdf.findall("joint"):
            p, c = joint.find("parent").get("link"), joint.find("child").get("link")
            parent[c] = (p, joint.get("name"), joint.get("type"))
            children.setdefault(p, []).append(c)
            if joint.find("mimic") is not None:
                mimic.add(joint.get("name"))
        links = [link.get("name") for link in urdf.findall("link")]
        roots = [link for link in links if link not in parent]
        if len(roots) != 1:
            raise T2RError(f"URDF must have exactly one root link, found {len(roots)}: {', '.join(roots)}")
        return cls(roots[0], parent, children, mimic)

    def leaves(self) -> list[str]:
        order, stack = [], [self.root]
        while stack:  # depth first, in file order
            link = stack.pop()
            order.append(link)
            stack.extend(reversed(self.children.get(link, [])))
        return [link for link in order if not self.children.get(link)]

    def own_branch_moves(self, leaf: str) -> bool:
        """Whether the branch from the leaf's last fork down to the leaf has a movable joint."""
        link = leaf
        while link in self.parent:
            up, _, jtype = self.parent[link]
            if jtype in MOVABLE:
                return True
            if len(self.children.get(up, [])) > 1:
                return False
            link = up
        return False


def _finger_of(link: str) -> tuple[str, int] | None:
    for finger, tip, pattern in FINGERS:
        if re.search(pattern, link, re.IGNORECASE):
            return finger, tip
    return None


def scaffold_hand(name: str, urdf_path: Path, out: Path, *, side: str | None = None, force: bool = False) -> ScaffoldResult:
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise T2RError(f"hand name {name!r} must be lower_snake_case (letters, digits, _)")
    if out.exists() and any(out.iterdir()) and not force:
        raise T2RError(f"--out: {out} exists and is not empty; use --force to overwrite")
    side = side or ("left" if "left" in name or "left" in urdf_path.stem.lower() else "right")
    if side not in ("left", "right"):
        raise T2RError(f"--side must be 'left' or 'right', got {side!r}")

    urdf = ET.parse(urdf_path).getroot()
    tree = UrdfTree.read(urdf)
    joints_in_order = [j for j in urdf.findall("joint")]
    actuated = [j.get("name") for j in joints_in_order if j.get("type") in MOVABLE and j.get("name") not in tree.mimic]
    mimic = [j.get("name") for j in joints_in_order if j.get("name") in tree.mimic]
    if not actuated:
        raise T2RError(f"{urdf_path.name}: no movable joints (revolute, continuous, prismatic) found")

    package = f"t2r_{name}"
    pkg_dir = out / package
    pkg_dir.mkdir(parents=True, exist_ok=True)
    warnings: list[str] = []

    # copy the meshes that exist, rewrite their paths; count the missing collision meshes
    missing: list[str] = []
    copied: dict[Path, str] = {}
    for tag in ("collision", "visual"):
        for element in urdf.iter(tag):
            for mesh in element.iter("mesh"):
                source = resolve_mesh(mesh.get("filename", ""), urdf_path.parent)
                if source is None:
                    if tag == "collision":
                        missing.append(mesh.get("filename", ""))
                    continue
                if source not in copied:
                    target = f"meshes/{len(copied):03d}_{source.name}"
                    (pkg_dir / "meshes").mkdir(exist_ok=True)
                    shutil.copyfile(source, pkg_dir / target)
                    copied[source] = target
                mesh.set("filename", copied[source])
    if missing:
        warnings.append(f"{len(missing)} collision mesh(es) are missing and will be dropped "
                        f"(collision.drop_missing_meshes = true); primitive collisions are kept")
    urdf_name = f"{name}.urdf"
    ET.ElementTree(urdf).write(pkg_dir / urdf_name, encoding="unicode", xml_declaration=True)

    tips: dict[str, str] = {}
    for leaf in tree.leaves():
        if tree.own_branch_moves(leaf):
            found = _finger_of(leaf)
            tips[leaf] = found[0] if found else "?"
    if "?" in tips.values():
        warnings.append("could not tell the finger of every fingertip from its link name; "
                        "check the keypoints section of the hand file")

    hand_file = pkg_dir / f"{name}.toml"
    hand_file.write_text(_hand_toml(name, side, urdf_name, tree.root, actuated, tips, bool(missing)))
    (pkg_dir / "__init__.py").write_text(_init_py(name))
    (out / "pyproject.toml").write_text(_pyproject(name, package))
    return ScaffoldResult(out, hand_file, actuated, mimic, tips, warnings)


def _keypoint_lines(tips: dict[str, str]) -> list[str]:
    lines, unknown = [], iter((8, 12, 16, 20, 4))
    used: set[int] = set()
    for link, finger in tips.items():
        human = dict((f, t) for f, t, _ in FINGERS).get(finger)
        if human is None or human in used:
            human = next((t for t in unknown if t not in used), None)
            if human is None:
                continue
            lines.append(f"# TODO: the finger of {link!r} was guessed from its order in the URDF")
        used.add(human)
        lines += ["[[keypoints]]", f"human = {human}", f'frame = "{link}"', 'type = "site"', "weight = 1.0", ""]
    return lines


def _hand_toml(name: str, side: str, urdf: str, root: str, joints: list[str], tips: dict[str, str],
               drop_meshes: bool) -> str:
    joint_list = ",\n".join(f'    "{j}"' for j in joints)
    lines = [
        f"# Hand file for {name}, scaffolded by `t2r hands new` from {urdf}.",
        "# Every field is described in the toolkit docs (hand-file.md). Check it with: t2r hands check " + name,
        "",
        f'name = "{name}"',
        f'side = "{side}"',
        f'model = "{urdf}"',
        "",
        "# The actuated joints, in action order (mimic joints are coupled by the model and not listed).",
        f"joints = [\n{joint_list},\n]",
        "",
        "[base]",
        f'body = "{root}"',
        "# T_wrist_base: the pose of the base body in the human wrist (operator) frame: origin at the wrist,",
        "# z towards the middle-finger base, x out of the palm, y towards the thumb (right hand). Measure it.",
        "mount = { pos = [0.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }",
        "",
        "[actuators]",
        "kp = 2.0          # position gain [N m / rad]",
        "kv = 0.1          # damping [N m s / rad]",
        "armature = 0.001  # reflected rotor inertia [kg m^2]; keeps light links stable under stiff gains",
        "",
        "# Human MANO keypoint index -> robot frame. Fingertip frames of the URDF become sites of the same name.",
        *_keypoint_lines(tips),
        "# Tactile regions: one table per robot region, naming the geoms that form it and the human region",
        "# (T1-T5 fingertips thumb..little, P1-P4 palm quadrants) it pairs with, for example:",
        "#",
        "# [tactile_regions.index_tip]",
        '# geoms = ["<a geom on the index distal link>"]   # `t2r hands show ' + name + '` lists the geoms',
        '# human = "T2"',
        '# sensor = "twintac:1"                             # optional: the real sensor channel',
        "[tactile_regions]",
        "",
        "[collision]",
        f"drop_missing_meshes = {'true' if drop_meshes else 'false'}",
        "",
    ]
    return "\n".join(lines)


def _init_py(name: str) -> str:
    return f'''"""t2r hand plugin: {name} (scaffolded by `t2r hands new`)."""

from importlib.resources import files

from t2r_toolkit import hookimpl


@hookimpl
def t2r_hands(register):
    register(files(__package__) / "{name}.toml")
'''


def _pyproject(name: str, package: str) -> str:
    dist = f"t2r-{name.replace('_', '-')}"
    return f'''[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "{dist}"
version = "0.1.0"
description = "t2r-toolkit hand plugin: {name}"
requires-python = ">=3.11"
dependencies = ["t2r-toolkit"]

[project.entry-points.t2r]
{name} = "{package}"

[tool.setuptools]
packages = ["{package}"]

[tool.setuptools.package-data]
{package} = ["*.toml", "*.urdf", "meshes/*"]
'''

"""URDF files: read with yourdfpy, prepared for MuJoCo's importer.

`read_urdf` parses a URDF with yourdfpy (no meshes loaded) and turns every problem of the
file (not XML, not UTF-8, no ``<robot>``, a joint naming a missing link) into a one-line
`ConfigError` naming the file. `prepare_urdf` rewrites the parsed robot so that MuJoCo
imports it cleanly and predictably: every link stays a body (``fusestatic="false"``) so
the hand file can name any link, visuals are dropped (MuJoCo discards them), collisions
are named ``{link}`` (or ``{link}_{k}`` when a link has several), mesh paths are resolved
to existing files (optionally inside one folder), and missing meshes are reported or
dropped.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field
from pathlib import Path

import yourdfpy

from t2r_toolkit.errors import ConfigError

MOVABLE = ("revolute", "continuous", "prismatic")
"""URDF joint types with one degree of freedom (MuJoCo hinges and slides)."""
MUJOCO_COMPILER = ('<mujoco><compiler fusestatic="false" discardvisual="true" strippath="false" '
                   'balanceinertia="true" boundmass="1e-4" boundinertia="1e-9"/></mujoco>')
"""balanceinertia: many public URDFs carry inertias that violate the triangle inequality; boundmass/boundinertia:
links without an inertial (kinematic-only URDFs) get a tiny one so that they can be simulated."""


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


class _Writer(yourdfpy.URDF):
    """yourdfpy's writer, with the ``<mimic>`` elements it reads but does not write (yourdfpy 0.0.60)."""

    def _write_joint(self, xml_parent, joint):
        super()._write_joint(xml_parent, joint)
        if joint.mimic is not None and not len(xml_parent[-1].findall("mimic")):
            self._write_mimic(xml_parent[-1], joint.mimic)


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def read_urdf(path: Path) -> yourdfpy.URDF:
    """The URDF parsed by yourdfpy (no meshes loaded, no scene graph).

    yourdfpy recovers from malformed XML by parsing what it can; a hand model must not be
    half-read, so that case is an error too.
    """
    path = Path(path)
    name = path.name
    try:
        path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(str(path), "", "no such URDF file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(name, "", f"not a text (UTF-8) URDF file: byte {exc.start} is 0x{exc.object[exc.start]:02x}") \
            from None
    logger = logging.getLogger(yourdfpy.urdf.__name__)
    records, level, propagate = _Records(), logger.level, logger.propagate
    logger.addHandler(records)
    logger.setLevel(logging.DEBUG)
    logger.propagate = False  # its messages become our error, or are noise (meshes it cannot find)
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
    except Exception as exc:
        detail = next((m for m in records.messages if "line" in m), "") or f"{type(exc).__name__}: {exc}"
        raise ConfigError(name, "", f"not a valid URDF: {detail}") from None
    finally:
        logger.removeHandler(records)
        logger.setLevel(level)
        logger.propagate = propagate
    if "Using different parsing approach." in records.messages:
        raise ConfigError(name, "", f"not well-formed XML: {records.messages[0]}")
    _check_tree(name, urdf.robot)
    return urdf


def _check_tree(name: str, robot: yourdfpy.Robot) -> None:
    links = {link.name for link in robot.links}
    if not links:
        raise ConfigError(name, "", "the URDF has no <link>")
    for joint in robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise ConfigError(name, f"joint {joint.name!r}", f"{role} link {link!r} is not a link of the URDF")
        if joint.mimic is not None and joint.mimic.joint not in {j.name for j in robot.joints}:
            raise ConfigError(name, f"joint {joint.name!r}", f"mimics {joint.mimic.joint!r}, which is not a joint")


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


def mimic_of(robot: yourdfpy.Robot) -> dict[str, tuple[str, float, float]]:
    """joint -> (leader joint, multiplier, offset) of every URDF mimic joint."""
    return {j.name: (j.mimic.joint, float(j.mimic.multiplier if j.mimic.multiplier is not None else 1.0),
                     float(j.mimic.offset or 0.0)) for j in robot.joints if j.mimic is not None}


def frame_links(robot: yourdfpy.Robot) -> list[str]:
    """Leaf links hanging on a fixed joint (tip frames)."""
    parents = {j.parent for j in robot.joints}
    return [j.child for j in robot.joints if j.type == "fixed" and j.child not in parents]


def prepare_urdf(path: Path, *, drop_missing_meshes: bool = False, inside: Path | None = None) -> PreparedUrdf:
    """The URDF as MuJoCo should import it; ``inside``: mesh files must lie in this folder."""
    urdf = read_urdf(path)
    robot = copy.deepcopy(urdf.robot)
    out = PreparedUrdf(xml="")
    for link in robot.links:
        link.visuals = []
        kept = []
        for k, col in enumerate(link.collisions):
            if not col.name:
                col.name = link.name if len(link.collisions) == 1 else f"{link.name}_{k}"
            mesh = col.geometry.mesh if col.geometry is not None else None
            if mesh is None:
                kept.append(col)
                continue
            found = resolve_mesh(mesh.filename, path.parent)
            if found is not None:
                if inside is not None and not found.is_relative_to(inside):
                    raise ConfigError(path.name, f"link {link.name!r}", f"mesh {mesh.filename!r} lies outside the "
                                      f"hand's folder ({found}); pass --allow-outside to read it")
                mesh.filename = str(found)
                kept.append(col)
                continue
            out.missing_meshes.append((link.name, mesh.filename))
            if drop_missing_meshes:
                out.dropped.append(col.name)
            else:
                kept.append(col)
        link.collisions = kept
    out.joints = {j.name: j.type for j in robot.joints}
    out.mimic = mimic_of(robot)
    out.frame_links = frame_links(robot)
    out.xml = write_urdf(robot, mujoco=True)
    return out


def write_urdf(robot: yourdfpy.Robot, *, mujoco: bool = False) -> str:
    """The robot as URDF text (yourdfpy's writer); ``mujoco``: with the toolkit's MuJoCo compiler options."""
    logger = logging.getLogger(yourdfpy.urdf.__name__)
    level = logger.level
    logger.setLevel(logging.CRITICAL)  # it reports mesh paths it cannot resolve; they are ours to check
    try:
        text = _Writer(robot=robot, build_scene_graph=False, load_meshes=False).write_xml_string().decode()
    finally:
        logger.setLevel(level)
    if mujoco:
        start = text.index("<robot")
        end = text.index(">", start) + 1
        if text[end - 2] == "/":  # <robot name="x"/>: nothing inside
            text = text[:end - 2] + ">" + text[end:] + "</robot>"
            end -= 1
        text = text[:end] + MUJOCO_COMPILER + text[end:]
    return text

"""MJCF hand models: read before MuJoCo does, so that a bad file is a one-line error and stays contained.

`check_mjcf_files` reads the MJCF and its ``<include>`` files as XML and resolves every file
they name (includes; mesh, height-field and skin files under ``meshdir``/``assetdir``; texture
files under ``texturedir``) the way MuJoCo does, relative to the main model's folder. A file that
is not UTF-8 text or not well-formed XML, and a path that leaves the hand's folder (unless the
user passed ``--allow-outside``), is a `ConfigError` on the hand file's ``model`` field.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from t2r_toolkit.errors import ConfigError
from t2r_toolkit.hands.spec import HandSpec

MAX_INCLUDE_DEPTH = 8
MESH_LIKE = ("mesh", "hfield", "skin")


def _parse(spec: HandSpec, path: Path) -> ET.Element:
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(spec.file.name, "model", f"{path.name}: no such file ({path})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(spec.file.name, "model", f"{path.name}: not a text (UTF-8) MJCF file: byte {exc.start} is "
                          f"0x{exc.object[exc.start]:02x}") from None
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise ConfigError(spec.file.name, "model", f"{path.name}: not well-formed XML: {exc}") from None


def check_mjcf_files(spec: HandSpec, path: Path) -> list[Path]:
    """Every file the MJCF at ``path`` reads (itself first), each checked; see the module docstring."""
    root_dir = path.parent
    files = [path]
    meshdir = texturedir = Path()
    elements: list[ET.Element] = []

    def visit(p: Path, depth: int) -> None:
        if depth > MAX_INCLUDE_DEPTH:
            raise ConfigError(spec.file.name, "model", f"{p.name}: includes nested deeper than {MAX_INCLUDE_DEPTH}")
        root = _parse(spec, p)
        for element in root.iter():
            if element.tag == "include":
                target = spec.contained(root_dir / element.get("file", ""), "model", f"{p.name}: <include> file")
                files.append(target)
                visit(target, depth + 1)
            else:
                elements.append(element)

    visit(path, 0)
    for element in elements:
        if element.tag == "compiler":
            assetdir = element.get("assetdir")
            meshdir = Path(element.get("meshdir", assetdir or meshdir))
            texturedir = Path(element.get("texturedir", assetdir or texturedir))
    for element in elements:
        name = element.get("file")
        if not name or element.tag == "include":
            continue
        base = meshdir if element.tag in MESH_LIKE else texturedir if element.tag == "texture" else Path()
        target = Path(name) if Path(name).is_absolute() else root_dir / base / name
        files.append(spec.contained(target, "model", f"{path.name}: <{element.tag}> file"))
        for attr in ("fileright", "fileleft", "fileup", "filedown", "filefront", "fileback"):
            if element.get(attr):
                files.append(spec.contained(root_dir / texturedir / element.get(attr), "model",
                                            f"{path.name}: <{element.tag}> {attr}"))
    return files

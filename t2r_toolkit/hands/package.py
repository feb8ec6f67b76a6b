"""The files of a scaffolded hand plugin package: the hand file, the hook module, the ``pyproject.toml``."""

from __future__ import annotations

import mujoco
import numpy as np

from t2r_toolkit.hands.derive import HUMAN_TIP, Derived

HUMAN_DIP = {"thumb": 3, "index": 7, "middle": 11, "ring": 15, "little": 19}


def hand_toml(name: str, side: str, urdf: str, joints: list[str], derived: Derived, tips: dict, regions: dict,
              notes: list[str], model: mujoco.MjModel) -> str:
    """The hand file's text: what was derived (as comments), joints, mount, scale, keypoints, tactile regions."""
    T = derived.T_wrist_base
    pos = [round(float(v), 6) for v in T[:3, 3]]
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, T[:3, :3].reshape(-1))
    quat = [round(float(v), 6) for v in quat / np.linalg.norm(quat)]
    joint_list = ",\n".join(f'    "{j}"' for j in joints)
    lines = [
        f"# Hand file for {name}, scaffolded by `t2r hands new` from {urdf}.",
        "# Every field is described in the toolkit docs (hand-file.md). Check it with: t2r hands check " + name,
        "# What was derived from the model, and how sure:",
        *(f"#   {n}" for n in notes),
        "",
        f'name = "{name}"',
        f'side = "{side}"',
        f'model = "{urdf}"',
        "",
        "# The actuated joints, in action order (mimic joints are coupled by the model and not listed).",
        f"joints = [\n{joint_list},\n]",
        "",
        "[base]",
        f'body = "{derived.base}"',
        "# T_wrist_base: the pose of the base body in the human wrist (operator) frame: origin at the wrist,",
        "# z towards the middle-finger base, x out of the palm, y towards the thumb (right hand). Derived: the",
        "# robot's knuckles on the scaled human knuckles, palm frames aligned.",
        f"mount = {{ pos = {pos}, quat = {quat} }}",
        "",
        "[actuators]",
        "kp = 2.0          # position gain [N m / rad]",
        "kv = 0.1          # damping [N m s / rad]",
        "armature = 0.001  # reflected rotor inertia [kg m^2]; keeps light links stable under stiff gains",
        "",
        "[retarget]",
        f"scale = {derived.scale:.4f}   # " + ("robot / human finger length" if derived.scale != 1.0 else
                                             "a hand smaller than the human's is not scaled down (see above)"),
        "",
        "# Human MANO keypoint index -> robot frame. Tip frames that are leaf links of the URDF become sites.",
    ]
    for frame, (finger, _) in tips.items():
        if finger in HUMAN_TIP:
            lines += ["[[keypoints]]", f"human = {HUMAN_TIP[finger]}   # {finger} tip", f'frame = "{frame}"', ""]
    for f in derived.fingers:
        moving = [x for x in f.links if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, x) >= 0]
        if f.name in HUMAN_DIP and len(moving) >= 3:
            lines += ["[[keypoints]]", f"human = {HUMAN_DIP[f.name]}   # {f.name} distal joint", f'frame = "{f.distal}"',
                      'type = "body"', "weight = 0.2", ""]
    lines.append("# Tactile regions: the geoms whose contact force each sums, and the human region it pairs with.")
    for region, (geoms, human, description) in regions.items():
        lines += [f"[tactile_regions.{region}]", "geoms = [" + ", ".join(f'"{g}"' for g in geoms) + "]",
                  f'human = "{human}"', f'description = "{description}"', ""]
    return "\n".join(lines)


def init_py(name: str) -> str:
    return f'''"""t2r hand plugin: {name} (scaffolded by `t2r hands new`)."""

from importlib.resources import files

from t2r_toolkit import hookimpl


@hookimpl
def t2r_hands(register):
    register(files(__package__) / "{name}.toml")
'''


def pyproject(name: str, package: str) -> str:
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

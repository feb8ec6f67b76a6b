"""Forward kinematics of a reference joint table (shared/reference/hands/*.json) with plain numpy.

The tests compare the project's own models against these figures; this module is the independent side of
that comparison, so it uses nothing from the toolkit. URDF conventions: origin ``rpy`` is fixed-axis
roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)); a revolute joint rotates about its axis in the child frame.
"""

from __future__ import annotations

import numpy as np


def rpy_to_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def axis_angle(axis, angle: float) -> np.ndarray:
    """Rodrigues' rotation about ``axis`` by ``angle`` [rad]."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * (kx @ kx)


def homogeneous(rot: np.ndarray, pos) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = pos
    return out


def chain(reference: dict, link: str, root: str) -> list[dict]:
    """The table's joints from ``root`` down to ``link``, root first."""
    by_child = {j["child"]: j for j in reference["joints"]}
    joints = []
    while link in by_child:
        joints.append(by_child[link])
        link = by_child[link]["parent"]
    assert link == root, f"the chain ends at {link!r}, not at the root {root!r}"
    return joints[::-1]


def fk(reference: dict, link: str, q: dict[str, float], root: str) -> np.ndarray:
    """4x4 pose of ``link`` in the ``root`` frame for joint angles ``q`` by name (missing joints at 0)."""
    pose = np.eye(4)
    for joint in chain(reference, link, root):
        pose = pose @ homogeneous(rpy_to_matrix(joint["rpy"]), joint["xyz"])
        if joint["type"] == "revolute":
            pose = pose @ homogeneous(axis_angle(joint["axis"], q.get(joint["name"], 0.0)), np.zeros(3))
        else:
            assert joint["type"] == "fixed", joint["type"]
    return pose


def revolute(reference: dict) -> dict[str, dict]:
    return {j["name"]: j for j in reference["joints"] if j["type"] == "revolute"}

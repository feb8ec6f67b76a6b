"""Pose arithmetic of the scripted human: 4x4 transforms, minimum-jerk segments, continuous base angles.

A demonstrator's wrist moves in smooth point-to-point segments, as human reaching does: the position follows
the minimum-jerk profile ``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` (Flash & Hogan 1985; zero velocity and acceleration
at both ends) and the orientation slerps with the same ``s``. Transforms are ``T_world_x (4, 4)`` [m].
"""

from __future__ import annotations

import mujoco
import numpy as np

from t2r_toolkit.sensors.pose import matrix_to_pose, pose_to_matrix

__all__ = ["align", "interpolate", "matrix_to_pose", "min_jerk", "pose_to_matrix", "rotation", "transform",
           "unwrap_angles"]


def min_jerk(u: float) -> float:
    """The minimum-jerk fraction ``s`` in [0, 1] at normalised time ``u`` (clipped to [0, 1])."""
    u = min(1.0, max(0.0, float(u)))
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def transform(R: np.ndarray | None = None, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A (4, 4) transform from a rotation ``R (3, 3)`` (identity when None) and a position ``p (3,)`` [m]."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


def rotation(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` [rad] about ``axis`` (normalised)."""
    axis = np.asarray(axis, float)
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, axis / np.linalg.norm(axis), float(angle))
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, float).reshape(9))
    return q


def interpolate(T0: np.ndarray, T1: np.ndarray, s: float) -> np.ndarray:
    """The pose a fraction ``s`` of the way from ``T0`` to ``T1``: linear position, slerp (shortest arc)."""
    q0, q1 = _quat(T0[:3, :3]), _quat(T1[:3, :3])
    if q0 @ q1 < 0:
        q1 = -q1
    dq = np.zeros(3)
    mujoco.mju_subQuat(dq, q1, q0)  # rotation vector taking q0 to q1, in q0's frame
    q = q0.copy()
    mujoco.mju_quatIntegrate(q, dq, float(s))
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return transform(R.reshape(3, 3), T0[:3, 3] + s * (T1[:3, 3] - T0[:3, 3]))


def align(a_from, n_from, a_to, n_to) -> np.ndarray:
    """The rotation ``R (3, 3)`` with ``R a_from = a_to`` exactly and ``R n_from`` as close to ``n_to`` as that
    allows (both ``n`` are orthogonalised against their ``a``): turns a hand-frame grasp axis and palm direction
    onto the directions a task wants in the world."""

    def frame(a, n):
        a = np.asarray(a, float) / np.linalg.norm(a)
        n = np.asarray(n, float) - a * (a @ n)
        norm = np.linalg.norm(n)
        if norm < 1e-6:
            raise ValueError("align: the secondary direction is parallel to the primary one")
        n = n / norm
        return np.column_stack([a, n, np.cross(a, n)])

    return frame(a_to, n_to) @ frame(a_from, n_from).T


def unwrap_angles(q: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """Floating-base values ``(6,)`` with the three hinge angles shifted by multiples of 2 pi to lie closest to
    ``previous``: a wrist turning through +-pi keeps turning instead of flipping back."""
    q = np.array(q, float)
    if previous is not None:
        q[3:] = previous[3:] + (q[3:] - previous[3:] + np.pi) % (2 * np.pi) - np.pi
    return q

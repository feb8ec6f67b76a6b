"""Poses, rotations and quaternions: the one place for them.

Conventions: quaternions are wxyz, poses 7-vectors ``[x y z qw qx qy qz]`` [m], transforms (4, 4) homogeneous
matrices named ``T_parent_child``. The floating base of a robot hand is six joints (slides x y z [m], then hinges
about x, y, z [rad]: intrinsic XYZ Euler angles), see `base_joints_from_pose`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np


# -- rotations and quaternions ------------------------------------------------------------------------
def quat_to_matrix(q) -> np.ndarray:
    """(3, 3) rotation matrix of a wxyz quaternion (normalised first)."""
    q = np.asarray(q, float)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q / np.linalg.norm(q))
    return R.reshape(3, 3)


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """A rotation matrix (3, 3) as a unit quaternion wxyz."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, float).reshape(9))
    return q


def yaw_quat(yaw: float) -> np.ndarray:
    """wxyz rotation by ``yaw`` [rad] about world z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def quat_mul(a, b) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, float), np.asarray(b, float))
    return out


def quat_angle(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Relative rotation angle [rad] in [0, π] between unit quaternions (..., 4) wxyz (sign-invariant)."""
    dot = np.abs(np.sum(q * r, axis=-1)) / (np.linalg.norm(q, axis=-1) * np.linalg.norm(r, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def quat_error_rotvec(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The rotation from ``ref`` to ``q`` (..., 4) as a rotation vector (..., 3) [rad], in ``ref``'s frame."""
    w0, v0 = ref[..., :1], -ref[..., 1:]  # conj(ref)
    w1, v1 = q[..., :1], q[..., 1:]
    w = w0 * w1 - np.sum(v0 * v1, axis=-1, keepdims=True)
    v = w0 * v1 + w1 * v0 + np.cross(v0, v1)
    v = np.where(w < 0, -v, v)  # the short way round
    w = np.abs(w)
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    return np.where(s > 1e-12, v / np.maximum(s, 1e-12) * angle, 2.0 * v)


def continuous_quats(q: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions with signs flipped so that consecutive ones have a non-negative dot product."""
    dots = np.sum(q[1:] * q[:-1], axis=1)
    signs = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return q * signs[:, None]


def slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """(M, 4) unit quaternions between ``q0`` and ``q1`` (M, 4) at fractions ``alpha`` (M,), shortest arc."""
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < 1e-9
    w0 = np.where(small, 1.0 - alpha, np.sin((1.0 - alpha) * theta) / np.where(small, 1.0, sin))
    w1 = np.where(small, alpha, np.sin(alpha * theta) / np.where(small, 1.0, sin))
    out = w0[:, None] * q0 + w1[:, None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


# -- poses and transforms ------------------------------------------------------------------------
def pose_to_matrix(pose) -> np.ndarray:
    pose = np.asarray(pose, float)
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, pose[3:7] / np.linalg.norm(pose[3:7]))
    T = np.eye(4)
    T[:3, :3] = mat.reshape(3, 3)
    T[:3, 3] = pose[:3]
    return T


def matrix_to_pose(T: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).reshape(9))
    return np.concatenate([T[:3, 3], quat])


def limit_pose_step(previous: np.ndarray, pose: np.ndarray, max_m: float, max_rad: float) -> np.ndarray | None:
    """``pose`` (7,) moved from ``previous`` (7,) by at most ``max_m`` [m] (position) and ``max_rad`` [rad]
    (rotation, along the shortest arc); None when it is within both bounds already."""
    d = pose[:3] - previous[:3]
    move = math.sqrt(float(d @ d))
    rotvec = quat_error_rotvec(np.asarray(pose[3:], float), np.asarray(previous[3:], float))  # in previous's frame
    angle = math.sqrt(float(rotvec @ rotvec))
    if move <= max_m and angle <= max_rad:
        return None
    out = np.array(pose, float)
    if move > max_m:
        out[:3] = previous[:3] + d * (max_m / move)
    if angle > max_rad:
        step = np.empty(4)
        mujoco.mju_axisAngle2Quat(step, rotvec / angle, max_rad)
        out[3:] = quat_mul(previous[3:], step)
    return out


def invert(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def body_matrix(data: mujoco.MjData, body: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.xmat[body].reshape(3, 3)
    T[:3, 3] = data.xpos[body]
    return T


def base_joints_from_pose(T_parent_root: np.ndarray, T_root0: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """The 6 floating-base joints (slides x y z, then hinges about x, y, z: intrinsic XYZ) that put the root body at
    ``T_parent_root`` when its rest pose in the parent is ``T_root0``. Angles are unwrapped towards ``previous``."""
    T = invert(T_root0) @ T_parent_root
    R = T[:3, :3]
    b = math.asin(max(-1.0, min(1.0, R[0, 2])))
    a = math.atan2(-R[1, 2], R[2, 2])
    c = math.atan2(-R[0, 1], R[0, 0])
    angles = np.array([a, b, c])
    if previous is not None:
        for i in (0, 2):  # the middle angle of XYZ Euler angles stays in [-pi/2, pi/2]
            angles[i] += 2 * np.pi * np.round((previous[3 + i] - angles[i]) / (2 * np.pi))
            angles[i] = float(np.clip(angles[i], -2 * np.pi, 2 * np.pi))
    return np.concatenate([T[:3, 3], angles])


def root_pose_from_base_joints(q_base: np.ndarray, T_root0: np.ndarray) -> np.ndarray:
    """T_parent_root (4, 4) of the floating base joints ``q_base`` (6,): the inverse of `base_joints_from_pose`."""
    a, b, c = q_base[3:]
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    Rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    Ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    Rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = Rx @ Ry @ Rz
    T[:3, 3] = q_base[:3]
    return T_root0 @ T


def interp_poses(t_src: np.ndarray, poses: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 7) poses resampled at times ``t`` (linear position, slerp rotation, held at the ends)."""
    if len(t_src) == len(t) and np.allclose(t_src, t):
        return poses.copy()
    idx = np.clip(np.searchsorted(t_src, t) - 1, 0, len(t_src) - 2) if len(t_src) > 1 else np.zeros(len(t), int)
    if len(t_src) == 1:
        return np.repeat(poses[:1], len(t), axis=0)
    t0, t1 = t_src[idx], t_src[idx + 1]
    alpha = np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
    out = np.empty((len(t), 7))
    out[:, :3] = poses[idx, :3] + alpha[:, None] * (poses[idx + 1, :3] - poses[idx, :3])
    out[:, 3:] = slerp(poses[idx, 3:], poses[idx + 1, 3:], alpha)
    return out

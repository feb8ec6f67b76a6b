"""The student's per-frame input vector, computed the same way from a training rollout and from a live tick.

One frame (``F = dof + 6 + 9 + K + 1`` numbers):

- ``dof + 6``: the plain kinematic reference of the hand motion (`kinematic`: hand joints [rad], then the floating
  base's slides [m] and hinges [rad]), what `KinematicRetargeter` outputs for the frame;
- ``9``: the tracked object pose in the hand's base frame: position [m] and the first two columns of the rotation
  matrix (a continuous rotation representation, Zhou et al. 2019);
- ``K``: c_H, the human's binarised touch on the hand's regions (0/1), zeros when masked;
- ``1``: 1 when c_H is masked (no glove, or tactile dropout in training), else 0.
"""

from __future__ import annotations

import numpy as np

from t2r_toolkit.geometry import invert, pose_to_matrix


def object_in_base(base_pose: np.ndarray, object_pose: np.ndarray) -> np.ndarray:
    """(9,) or (T, 9): T_base_obj of world poses ``base_pose`` and ``object_pose`` (7,) or (T, 7) [x y z qw qx qy qz],
    as its position and the first two columns of its rotation."""
    base_pose, object_pose = np.asarray(base_pose, float), np.asarray(object_pose, float)
    single = base_pose.ndim == 1
    base_pose, object_pose = np.atleast_2d(base_pose), np.atleast_2d(object_pose)
    out = np.zeros((len(base_pose), 9))
    for k, (b, o) in enumerate(zip(base_pose, object_pose)):
        T = invert(pose_to_matrix(b)) @ pose_to_matrix(o)
        out[k, :3], out[k, 3:6], out[k, 6:] = T[:3, 3], T[:3, 0], T[:3, 1]
    return out[0] if single else out


def frame_features(reference: np.ndarray, object_base: np.ndarray, touch: np.ndarray | None) -> np.ndarray:
    """The input rows of ``reference`` (..., dof + 6), ``object_base`` (..., 9) and ``touch`` (..., K) bool, or None
    for no glove (then ``K`` must come from the caller's zeros: pass ``np.zeros(K, bool)`` and use `mask_touch`)."""
    reference, object_base = np.asarray(reference, np.float32), np.asarray(object_base, np.float32)
    touch = np.asarray(touch, np.float32)
    flag = np.zeros((*reference.shape[:-1], 1), np.float32)
    return np.concatenate([reference, object_base, touch, flag], axis=-1)


def mask_touch(features: np.ndarray, K: int) -> np.ndarray:
    """``features`` with c_H zeroed and the mask flag set (in place on a copy), on the last axis."""
    out = np.array(features, np.float32, copy=True)
    out[..., -1 - K:-1] = 0.0
    out[..., -1] = 1.0
    return out


def feature_size(dof: int, K: int) -> int:
    return dof + 6 + 9 + K + 1

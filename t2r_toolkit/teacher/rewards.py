"""The teacher's reward terms (paper eqs. 2-6), on batches of environments.

Shapes: ``N`` environments, ``K`` tactile regions, ``A`` actuated DoF (hand joints, then the 6 floating-base joints).

- ``r_obj = -w_p e_pos^2 - w_r e_rot^2``: object position error [m] and relative rotation angle [rad], each
  saturated at a cap (`RewardConfig.position_error_cap`, ``rotation_error_cap``);
- ``r_tac = -D(c_H, c_R) - λΔ D(Δc_H, Δc_R)``, ``D(u, v) = mean_k |u_k - v_k|``, ``Δc_t = c_t - c_{t-1}``;
- ``r_act = -Σ_i max(0, |a_i| - a_i^max)^2`` with the hand file's residual limits.

`reward_terms` returns the weighted terms by name (``object``, ``tactile``, ``action``) and their sum; the
environment logs each as ``reward/<name>``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from t2r_toolkit.geometry import quat_angle
from t2r_toolkit.hands.model import BASE_JOINTS
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.teacher.config import RewardConfig

TERMS = ("object", "tactile", "action")


def residual_limits(spec: HandSpec) -> np.ndarray:
    """``a_max`` (A,): per hand joint (the file's ``joints`` override or ``default``) [rad], then the base's
    x, y, z [m] and rx, ry, rz [rad]."""
    lim = spec.residual_limits
    fingers = [lim.joints.get(name, lim.default) for name in spec.joints]
    base = [lim.base_position] * 3 + [lim.base_rotation] * 3
    assert len(base) == len(BASE_JOINTS)
    return np.asarray(fingers + base, float)


def object_reward(pos: np.ndarray, quat: np.ndarray, ref_pos: np.ndarray, ref_quat: np.ndarray,
                  w_p: float, w_r: float, pos_cap: float = np.inf, rot_cap: float = np.inf
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(r_obj, e_pos [m], e_rot [rad])`` each (N,), from poses (N, 3) + (N, 4) against the reference; the errors
    enter the reward saturated at ``pos_cap`` and ``rot_cap`` (the returned errors are not)."""
    e_pos = np.linalg.norm(pos - ref_pos, axis=-1)
    e_rot = quat_angle(quat, ref_quat)
    return -w_p * np.minimum(e_pos, pos_cap)**2 - w_r * np.minimum(e_rot, rot_cap)**2, e_pos, e_rot


def contact_distance(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """D(u, v): mean absolute difference over the K regions, (N, K) x 2 -> (N,)."""
    return np.mean(np.abs(np.asarray(u, float) - np.asarray(v, float)), axis=-1)


def tactile_reward(c_h: np.ndarray, c_r: np.ndarray, c_h_prev: np.ndarray, c_r_prev: np.ndarray,
                   transition_weight: float) -> np.ndarray:
    """``r_tac`` (N,) from binary contacts (N, K): human preference and robot, now and one frame before."""
    c_h, c_r = np.asarray(c_h, float), np.asarray(c_r, float)
    dh, dr = c_h - np.asarray(c_h_prev, float), c_r - np.asarray(c_r_prev, float)
    return -contact_distance(c_h, c_r) - transition_weight * contact_distance(dh, dr)


def action_penalty(a: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    """``r_act`` (N,): zero while every |a_i| <= a_max_i, then minus the summed squared excess (a in joint units)."""
    excess = np.maximum(0.0, np.abs(a) - a_max)
    return -np.sum(excess**2, axis=-1)


@dataclass(frozen=True)
class RewardTerms:
    """One step's rewards for N environments, with the errors behind them."""

    total: np.ndarray
    weighted: dict[str, np.ndarray]
    """``object``, ``tactile``, ``action``: λ-weighted terms (N,)."""
    position_error: np.ndarray
    """[m] (N,)"""
    rotation_error: np.ndarray
    """[rad] (N,)"""
    contact_mismatch: np.ndarray
    """D(c_H, c_R) (N,)"""


def reward_terms(cfg: RewardConfig, *, pos, quat, ref_pos, ref_quat, c_h, c_r, c_h_prev, c_r_prev, a,
                 a_max) -> RewardTerms:
    r_obj, e_pos, e_rot = object_reward(pos, quat, ref_pos, ref_quat, cfg.position_weight, cfg.rotation_weight,
                                        cfg.position_error_cap, cfg.rotation_error_cap)
    r_tac = tactile_reward(c_h, c_r, c_h_prev, c_r_prev, cfg.transition_weight)
    r_act = action_penalty(a, a_max)
    weighted = {"object": cfg.object * r_obj, "tactile": cfg.tactile * r_tac, "action": cfg.action * r_act}
    total = weighted["object"] + weighted["tactile"] + weighted["action"]
    return RewardTerms(total, weighted, e_pos, e_rot, contact_distance(c_h, c_r))

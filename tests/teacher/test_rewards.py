"""Reward terms (paper eqs. 2-6) against hand-computed values; the residual penalty is zero inside the limits."""

from __future__ import annotations

import numpy as np
import pytest
from teacher_helpers import leap

from t2r_toolkit.geometry import quat_angle, quat_error_rotvec
from t2r_toolkit.teacher.config import RewardConfig
from t2r_toolkit.teacher.rewards import (
    action_penalty,
    contact_distance,
    object_reward,
    residual_limits,
    reward_terms,
    tactile_reward,
)


def yaw(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def test_object_reward_is_minus_weighted_squared_errors():
    pos, ref = np.array([[0.03, 0.04, 0.0]]), np.zeros((1, 3))
    r, e_pos, e_rot = object_reward(pos, yaw(0.5)[None], ref, yaw(0.0)[None], w_p=400.0, w_r=4.0)
    assert e_pos[0] == pytest.approx(0.05) and e_rot[0] == pytest.approx(0.5)
    assert r[0] == pytest.approx(-(400 * 0.05**2 + 4 * 0.5**2))  # = -2
    far, e_far, _ = object_reward(np.array([[3.0, 0, 0]]), yaw(2.5)[None], ref, yaw(0.0)[None], 400.0, 4.0,
                                  pos_cap=0.2, rot_cap=1.5)
    assert e_far[0] == 3.0 and far[0] == pytest.approx(-(400 * 0.2**2 + 4 * 1.5**2))  # saturated, not -3600


def test_rotation_error_is_sign_invariant_and_matches_the_rotation_vector():
    q = yaw(0.7)
    assert quat_angle(q, -q) == pytest.approx(0.0, abs=1e-7)
    assert quat_angle(q, yaw(0.2)) == pytest.approx(0.5)
    v = quat_error_rotvec(q[None], yaw(0.2)[None])[0]
    np.testing.assert_allclose(v, [0, 0, 0.5], atol=1e-12)
    np.testing.assert_allclose(quat_error_rotvec(-q[None], yaw(0.2)[None])[0], [0, 0, 0.5], atol=1e-12)
    assert np.all(quat_error_rotvec(q[None], q[None]) == 0)


def test_tactile_reward_matches_the_state_and_the_transitions():
    c_h, c_r = np.array([[1, 1, 0, 0]]), np.array([[1, 0, 1, 0]])
    c_h_prev, c_r_prev = np.array([[0, 1, 0, 0]]), np.zeros((1, 4))
    assert contact_distance(c_h, c_r)[0] == 0.5
    # D(c_H, c_R) = 2/4; Δc_H = [1,0,0,0], Δc_R = [1,0,1,0]: D = 1/4
    assert tactile_reward(c_h, c_r, c_h_prev, c_r_prev, 0.5)[0] == pytest.approx(-0.5 - 0.5 * 0.25)
    assert tactile_reward(c_h, c_h, c_h_prev, c_h_prev, 0.5)[0] == 0.0  # a perfect match costs nothing
    # a contact that is on both sides but started at another time still costs the transition term
    assert tactile_reward(c_h, c_h, c_h_prev, c_h, 1.0)[0] == pytest.approx(-0.25)


def test_residual_limits_come_from_the_hand_file():
    spec = leap()
    a_max = residual_limits(spec)
    assert a_max.shape == (spec.dof + 6,)
    np.testing.assert_allclose(a_max, [0.25] * 16 + [0.02] * 3 + [0.10] * 3)
    custom = spec.model_copy(update={"residual_limits": spec.residual_limits.model_copy(update={"joints": {"3": 0.5}})})
    assert residual_limits(custom)[3] == 0.5 and residual_limits(custom)[2] == 0.25


def test_residual_penalty_is_zero_inside_the_limits_and_quadratic_outside():
    a_max = residual_limits(leap())
    rng = np.random.default_rng(0)
    inside = rng.uniform(-1, 1, (500, len(a_max))) * a_max
    assert np.all(action_penalty(inside, a_max) == 0.0)
    assert np.all(action_penalty(np.stack([a_max, -a_max]), a_max) == 0.0)  # the boundary is free too
    a = np.zeros((1, len(a_max)))
    a[0, 0], a[0, 16], a[0, 21] = 0.35, -0.05, 0.1  # 0.1 rad, 0.03 m over; the last exactly at its limit
    assert action_penalty(a, a_max)[0] == pytest.approx(-(0.1**2 + 0.03**2))


def test_reward_terms_are_weighted_and_summed():
    cfg = RewardConfig(object=2.0, tactile=0.5, action=3.0)
    K, A = 8, 22
    a_max = residual_limits(leap())
    a = np.zeros((1, A))
    a[0, 0] = 0.45
    kw = {"pos": np.array([[0.01, 0, 0]]), "quat": yaw(0.1)[None], "ref_pos": np.zeros((1, 3)),
          "ref_quat": yaw(0)[None], "c_h": np.eye(K)[:1], "c_r": np.zeros((1, K)), "c_h_prev": np.zeros((1, K)),
          "c_r_prev": np.zeros((1, K)), "a": a, "a_max": a_max}
    terms = reward_terms(cfg, **kw)
    obj = -(400 * 0.01**2 + 4 * 0.1**2)
    tac = -(1 / 8) - 0.5 * (1 / 8)
    act = -(0.2**2)
    assert terms.weighted["object"][0] == pytest.approx(2.0 * obj)
    assert terms.weighted["tactile"][0] == pytest.approx(0.5 * tac)
    assert terms.weighted["action"][0] == pytest.approx(3.0 * act)
    assert terms.total[0] == pytest.approx(2.0 * obj + 0.5 * tac + 3.0 * act)
    no_tactile = reward_terms(cfg.model_copy(update={"tactile": 0.0}), **kw)
    assert no_tactile.weighted["tactile"][0] == 0.0 and no_tactile.total[0] == pytest.approx(2.0 * obj + 3.0 * act)

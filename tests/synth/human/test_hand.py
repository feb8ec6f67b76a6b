"""The simulated human hand: keypoint FK, anthropometric scaling, operator-frame chirality, actuation."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.model import BASE_JOINTS
from t2r_toolkit.sim.scene import new_scene
from t2r_toolkit.synth.human import (
    JOINT_NAMES,
    HumanHandParams,
    attach_human_hand,
    build_human_hand,
    human_operator_frame,
    keypoints_operator,
    operator_frame_from_keypoints,
)

FINGER_KP = {"index": (5, 6, 7, 8), "middle": (9, 10, 11, 12), "ring": (13, 14, 15, 16), "little": (17, 18, 19, 20)}
THUMB_KP = (1, 2, 3, 4)


def _pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random mount pose (pos, quat wxyz), so that no test passes by an identity transform."""
    q = rng.normal(size=4)
    return rng.uniform(-0.3, 0.3, 3) + [0, 0, 0.5], q / np.linalg.norm(q)


def _at(model, hand, q) -> mujoco.MjData:
    data = mujoco.MjData(model)
    hand.set_q(data, q)
    mujoco.mj_kinematics(model, data)
    return data


@pytest.mark.parametrize("side", ["right", "left"])
def test_model_has_the_joints_sites_and_actuators_of_a_human_hand(side):
    model, hand = build_human_hand(side=side)
    assert hand.joint_names == JOINT_NAMES and hand.dof == 20
    assert model.nu == 26 and len(hand.actuator_ids) == 26
    assert [model.joint(int(i)).name for i in hand.joint_ids] == [f"human/{n}" for n in JOINT_NAMES]
    assert [model.actuator(int(i)).name for i in hand.actuator_ids[20:]] == [f"human/act_{n}" for n in BASE_JOINTS]
    assert [model.site(int(i)).name for i in hand.keypoint_site_ids] == [f"human/kp_{k:02d}" for k in range(21)]
    assert len(hand.taxels) == 132 and len(set(hand.taxel_slots)) == 132
    # ranges are in radians (the MjSpec default would read them as degrees)
    pip = hand.joint_names.index("index_pip")
    assert model.jnt_range[hand.joint_ids[pip], 1] == pytest.approx(1.83)
    assert np.all(model.body_gravcomp[hand.body_ids] == 1.0)
    assert model.neq == 4  # DIP-PIP couplings


@pytest.mark.parametrize("scale", [0.9, 1.0, 1.1])
def test_bone_lengths_and_keypoints_scale_with_the_person(scale):
    params = replace(HumanHandParams(), scale=scale)
    model, hand = build_human_hand(params)
    kp = hand.keypoints_operator(_at(model, hand, np.zeros(20)))
    for f, chain in enumerate(FINGER_KP.values()):
        bones = np.linalg.norm(np.diff(kp[list(chain)], axis=0), axis=1)
        np.testing.assert_allclose(bones, scale * np.array(params.finger_lengths[f]), atol=1e-9)
        np.testing.assert_allclose(kp[chain[0]], scale * np.array(params.mcp[f]), atol=1e-9)
    thumb = np.linalg.norm(np.diff(kp[list(THUMB_KP)], axis=0), axis=1)
    np.testing.assert_allclose(thumb, scale * np.array(params.thumb_lengths), atol=1e-9)
    assert np.linalg.norm(kp[12] - kp[0]) == pytest.approx(params.hand_length, abs=1e-9)
    assert 0.16 < params.hand_length < 0.21


@pytest.mark.parametrize("side", ["right", "left"])
def test_finger_flexion_fk_curls_towards_the_palm(side):
    params = HumanHandParams()
    model, hand = build_human_hand(params, side=side, pos=(0.1, -0.2, 0.4), quat=(0.5, 0.5, -0.5, 0.5))
    L = params.finger_lengths[0]
    mcp, pip = 0.6, 0.9
    q = np.zeros(20)
    q[JOINT_NAMES.index("index_mcp_flex")], q[JOINT_NAMES.index("index_pip")] = mcp, pip
    kp = hand.keypoints_operator(_at(model, hand, hand.coupled(q)))
    dip = 0.7 * pip
    expect = [kp[5] + L[0] * np.array([np.sin(mcp), 0, np.cos(mcp)])]
    expect.append(expect[0] + L[1] * np.array([np.sin(mcp + pip), 0, np.cos(mcp + pip)]))
    expect.append(expect[1] + L[2] * np.array([np.sin(mcp + pip + dip), 0, np.cos(mcp + pip + dip)]))
    np.testing.assert_allclose(kp[6:9], expect, atol=1e-9)
    # a spread moves the index away from the middle finger, i.e. towards the thumb on both sides
    q = np.zeros(20)
    q[JOINT_NAMES.index("index_mcp_abd")] = 0.3
    kp = hand.keypoints_operator(_at(model, hand, q))
    thumb_dir = np.sign(kp[4, 1])
    assert (kp[8, 1] - kp[5, 1]) * thumb_dir > 0.02


@pytest.mark.parametrize("side", ["right", "left"])
def test_operator_frame_chirality(side):
    rng = np.random.default_rng(7)
    pos, quat = _pose(rng)
    model, hand = build_human_hand(side=side, pos=pos, quat=quat)
    q = np.zeros(20)
    fist = [n for n in JOINT_NAMES if n.endswith(("mcp_flex", "pip"))]
    q[[JOINT_NAMES.index(n) for n in fist]] = 1.0
    data = _at(model, hand, hand.coupled(q))
    T = human_operator_frame(model, data)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    kp_world = hand.keypoints_world(data)
    np.testing.assert_allclose(T[:3, 3], kp_world[0], atol=1e-12)
    np.testing.assert_allclose(R[:, 2], (kp_world[9] - kp_world[0]) / np.linalg.norm(kp_world[9] - kp_world[0]))
    kp = keypoints_operator(model, data)
    # y: towards the thumb for a right hand, towards the little finger for a left hand
    towards_thumb = kp[[1, 2, 3, 4], 1].mean() - kp[[17, 18, 19, 20], 1].mean()
    assert (towards_thumb > 0.03) if side == "right" else (towards_thumb < -0.03)
    assert (kp[17, 1] - kp[5, 1] > 0.05) == (side == "left")
    # x: out of the palm, checked independently of the keypoints: flexed fingertips and the glove's taxels
    assert np.all(kp[[8, 12, 16, 20], 0] > 0.03)
    taxels = (data.site_xpos[hand.taxel_site_ids] - T[:3, 3]) @ R
    assert np.all(taxels[[t.part == "palm" for t in hand.taxels], 0] > 0.005)
    # the frame also equals the palm body's frame (the hand is built in its operator frame)
    np.testing.assert_allclose(R, data.xmat[hand.palm_body_id].reshape(3, 3), atol=1e-9)


def test_left_hand_is_the_mirrored_right_hand():
    rng = np.random.default_rng(1)
    q = rng.uniform(0.0, 0.8, 20)
    kps = {}
    for side in ("right", "left"):
        model, hand = build_human_hand(side=side)
        kps[side] = hand.keypoints_operator(_at(model, hand, hand.coupled(q)))
    np.testing.assert_allclose(kps["left"], kps["right"] * [1, -1, 1], atol=1e-9)


def test_operator_frame_from_keypoints_is_rotation_equivariant():
    model, hand = build_human_hand()
    kp = hand.keypoints_world(_at(model, hand, np.full(20, 0.3)))
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.array([0.8, 0.2, -0.4, 0.4]) / np.linalg.norm([0.8, 0.2, -0.4, 0.4]))
    R = R.reshape(3, 3)
    T0 = operator_frame_from_keypoints(kp, "right")
    T1 = operator_frame_from_keypoints(kp @ R.T + [1, 2, 3], "right")
    np.testing.assert_allclose(T1[:3, :3], R @ T0[:3, :3], atol=1e-12)


def test_from_seed_gives_plausible_distinct_people():
    people = [HumanHandParams.from_seed(s) for s in range(20)]
    assert HumanHandParams.from_seed(3) == HumanHandParams.from_seed(3)
    assert len({p.scale for p in people}) == 20
    assert all(0.88 <= p.scale <= 1.12 and 0.15 < p.hand_length < 0.22 for p in people)
    _, hand = build_human_hand(people[5], side="left")
    assert hand.params == people[5]
    with pytest.raises(ValueError, match="scale"):
        HumanHandParams(scale=3.0)


def test_actuators_track_targets_stably_and_the_base_follows_a_pose():
    model, hand = build_human_hand(HumanHandParams.from_seed(2), pos=(0, 0, 0.5))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    target = hand.coupled(rng.uniform(hand.lower, hand.upper))
    T_goal = np.eye(4)
    R = np.zeros(9)
    mujoco.mju_axisAngle2Quat(quat := np.zeros(4), np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]), 0.7)
    mujoco.mju_quat2Mat(R, quat)
    T_goal[:3, :3] = R.reshape(3, 3)
    T_goal[:3, 3] = [0.05, -0.03, 0.55]
    hand.set_targets(data, target, base=hand.base_q(T_goal))
    for _ in range(1500):  # 3 s at the shared 2 ms step
        mujoco.mj_step(model, data)
    q = hand.get_q(data)
    assert np.all(np.isfinite(data.qpos)) and np.abs(data.qvel).max() < 0.5
    assert np.all(q >= hand.lower - 0.02) and np.all(q <= hand.upper + 0.02)
    assert np.mean(np.abs(q - target) < 0.05) > 0.8  # self-collisions may stop a finger short
    T = hand.operator_frame(data)
    np.testing.assert_allclose(T[:3, 3], T_goal[:3, 3], atol=2e-3)
    assert np.degrees(np.arccos((np.trace(T[:3, :3].T @ T_goal[:3, :3]) - 1) / 2)) < 1.0


def test_dip_follows_pip():
    model, hand = build_human_hand()
    data = mujoco.MjData(model)
    q = np.zeros(20)
    q[JOINT_NAMES.index("middle_pip")] = 1.2
    hand.set_targets(data, q)
    for _ in range(500):
        mujoco.mj_step(model, data)
    got = hand.get_q(data)
    assert got[JOINT_NAMES.index("middle_pip")] == pytest.approx(1.2, abs=0.03)
    assert got[JOINT_NAMES.index("middle_dip")] == pytest.approx(0.7 * 1.2, abs=0.03)


def test_unbound_hand_and_wrong_prefix_fail_clearly():
    scene = new_scene()
    hand = attach_human_hand(scene, prefix="demo/")
    with pytest.raises(T2RError, match="not bound"):
        _ = hand.qpos_adr
    model = scene.compile()
    assert hand.bind(model).bound
    with pytest.raises(T2RError, match="prefix 'human/'"):
        human_operator_frame(model, mujoco.MjData(model))
    with pytest.raises(T2RError, match="unknown hand side"):
        build_human_hand(side="both")

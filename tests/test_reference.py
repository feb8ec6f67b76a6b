"""The kinematic reference (mink IK): round trips on every hand, limits, smoothing, collisions, objects, bad input."""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np
import pytest

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import base_joints_from_pose, invert, matrix_to_pose, pose_to_matrix
from t2r_toolkit.hands.model import build_hand
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.reference.collision import collision_groups, pair_distances, penetration_depths
from t2r_toolkit.reference.guards import KeypointError, chirality
from t2r_toolkit.reference.ik import KinematicReference
from t2r_toolkit.reference.limits import ContactAvoidanceLimit
from t2r_toolkit.reference.options import OptionsError, RetargetOptions
from t2r_toolkit.reference.surface import ObjectSurface
from t2r_toolkit.retarget.contract import Needs, Observation, Retargeter, RobotTarget
from t2r_toolkit.retarget.kinematic import KinematicRetargeter
from t2r_toolkit.retarget.offline import retarget_demo, retarget_keypoints
from t2r_toolkit.types import HandMotionFrame

HANDS = get_plugins().hands.names()
EXACT = {"scale": 1.0, "pinch": False, "collision": False, "lowpass_cutoff_hz": 0.0, "cold_start": "search"}
"""Options under which robot-made targets are exactly reachable (and reached from a cold start: the search; the
default fast cold start can leave a finger on another branch of reachable targets, docs/retargeting.md)."""

# -- a small human hand skeleton (MANO order, operator frame: x out of the palm, y to the thumb, z to the middle MCP)
MCP = {"index": (0.0, 0.022, 0.089), "middle": (0.0, 0.0, 0.092), "ring": (0.0, -0.0205, 0.087),
       "little": (0.0, -0.038, 0.079)}
LENGTHS = {"index": (0.040, 0.023, 0.022), "middle": (0.045, 0.027, 0.024), "ring": (0.042, 0.026, 0.023),
           "little": (0.033, 0.019, 0.021)}
THUMB_CMC, THUMB_DIR, THUMB_LEN = (0.012, 0.021, 0.030), (0.37, 0.51, 0.78), (0.046, 0.032, 0.028)


def human_keypoints(curl=(0.0,) * 5, spread: float = 0.0, side: str = "right") -> np.ndarray:
    """(21, 3) [m] keypoints of an adult hand; ``curl`` 0 (flat) .. 1 (fist) per finger, thumb first."""
    kp = np.zeros((21, 3))
    d = np.asarray(THUMB_DIR) / np.linalg.norm(THUMB_DIR)
    n = np.array([1.0, 0, 0]) - d[0] * d
    n /= np.linalg.norm(n)
    p = np.asarray(THUMB_CMC, float)
    kp[1] = p
    for k, (length, gain) in enumerate(zip(THUMB_LEN, (0.5, 0.6, 0.7))):
        a = curl[0] * gain
        d, n = np.cos(a) * d + np.sin(a) * n, -np.sin(a) * d + np.cos(a) * n
        p = p + length * d
        kp[2 + k] = p
    for f, finger in enumerate(MCP):
        p = np.asarray(MCP[finger], float)
        kp[5 + 4 * f] = p
        psi, phi = spread * (1.5 - f), 0.0
        for k, (length, gain) in enumerate(zip(LENGTHS[finger], (1.2, 1.5, 1.0))):
            phi += curl[1 + f] * gain
            p = p + length * np.array([np.sin(phi), np.cos(phi) * np.sin(psi), np.cos(phi) * np.cos(psi)])
            kp[6 + 4 * f + k] = p
    if side == "left":
        kp[:, 1] *= -1
    return kp


def frame(kp, t=0.0, wrist=(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0), side="right", object_pose=None) -> Observation:
    """One retargeter observation of keypoints ``kp`` (21, 3) (and the object's pose (7,), when given)."""
    hand = HandMotionFrame(t_device=t, t_host=t, wrist=np.asarray(wrist, float), keypoints=np.asarray(kp, float),
                           side=side)
    return Observation(t, hand, object_pose=None if object_pose is None else np.asarray(object_pose, float))


def robot_keypoints(ref: KinematicReference, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The keypoint frames of ``ref``'s hand at joints ``q``: IK-world positions (n, 3) and the (21, 3) human
    keypoints (operator frame, scale 1) that ask for exactly them."""
    data = mujoco.MjData(ref.model)
    data.qpos[:] = ref.q_rest
    ref.hand.set_q(data, q)
    mujoco.mj_kinematics(ref.model, data)
    pts = np.array([data.site_xpos[i] if kind == "site" else data.xpos[i] for kind, i in ref.frames])
    T = invert(ref.T_ik_wrist0)
    kp = human_keypoints()  # palm keypoints for the checks; the declared ones are overwritten
    kp[ref.human_index] = pts @ T[:3, :3].T + T[:3, 3]
    return pts, kp


def random_pose(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return np.concatenate([rng.uniform(-0.5, 0.5, 3), q / np.linalg.norm(q)])


# -- construction and equivalence with mink ----------------------------------------------------------
def test_options_are_validated_with_the_option_name():
    with pytest.raises(OptionsError, match="collision_gain"):
        RetargetOptions(collision_gain=2.0)
    with pytest.raises(OptionsError, match="wrist must be one of free, fixed"):
        RetargetOptions(wrist="loose")
    with pytest.raises(OptionsError, match="pinch_open_m"):
        RetargetOptions(pinch_close_m=0.05, pinch_open_m=0.03)


def test_defaults_come_from_the_hand_file():
    spec = get_plugins().hands.get("leap")
    opt = RetargetOptions().resolved(spec)
    assert opt.scale == spec.retarget.scale and opt.lowpass_cutoff_hz == spec.retarget.lowpass_cutoff_hz
    assert RetargetOptions(scale=1.6, lowpass_cutoff_hz=0).resolved(spec).lowpass_cutoff_hz == 0


def test_tips_only_drops_the_other_correspondences():
    spec = get_plugins().hands.get("leap")
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed", keypoints="tips", **EXACT))
    assert sorted(ref.human_index) == [4, 8, 12, 16] and len(spec.keypoints) == 8
    _, kp = robot_keypoints(ref, np.clip(0.4 * np.ones(16), ref.hand.lower, ref.hand.upper))
    assert ref.step(kp).error_m < 1e-3


def test_collision_groups_follow_the_tree():
    hand = build_hand(get_plugins().hands.get("leap"))
    groups = collision_groups(hand.model, hand.base_body_id)
    assert sorted(groups.fingers) == ["mcp_joint", "mcp_joint_2", "mcp_joint_3", "thumb_temp_base"]
    assert len(groups.palm) == 14  # 10 palm boxes + 4 palm pads
    names = {mujoco.mj_id2name(hand.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in groups.fingers["thumb_temp_base"]}
    assert "thumb_tip_pad" in names and "index_tip_pad" not in names
    pairs = groups.pairs("finger-palm")
    assert not np.isin(pairs, groups.finger_roots["mcp_joint"]).any()  # the first link sits on the palm


BRANCHING_HAND = """
<mujoco><worldbody><body name="palm"><geom type="box" size=".04 .01 .05"/>
  <body name="index" pos="0 .02 .05"><joint axis="1 0 0"/><geom type="capsule" fromto="0 0 0 0 0 .05" size=".008"/></body>
  <body name="hub" pos="0 -.02 .05"><joint axis="0 0 1"/><geom type="box" size=".01 .01 .005"/>
    <body name="ring" pos="0 .01 .005"><joint axis="1 0 0"/><geom type="capsule" fromto="0 0 0 0 0 .05" size=".008"/>
      <body name="ring_tip" pos="0 0 .05"/></body>
    <body name="little" pos="0 -.01 .005"><joint axis="1 0 0"/><geom type="capsule" fromto="0 0 0 0 0 .04" size=".008"/>
    </body></body></body></worldbody></mujoco>"""


def test_fingers_sharing_a_moving_link_are_separate_collision_groups():
    """The Schunk SVH's ring and little finger hang off one palm-curvature link: one subtree, two fingers (and the
    shared link), which the IK must keep apart like any two fingers."""
    model = mujoco.MjModel.from_xml_string(BRANCHING_HAND)
    body = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b): b for b in range(model.nbody)}
    groups = collision_groups(model, body["palm"])
    geoms_of = {name: tuple(np.nonzero(model.geom_bodyid == body[name])[0]) for name in ("hub", "ring", "little")}
    assert groups.fingers == {"index": tuple(np.nonzero(model.geom_bodyid == body["index"])[0]), **geoms_of}
    assert groups.finger_roots["ring"] == geoms_of["ring"]
    # the cold start mixes seeds per subtree: ring and little share the hub's joint
    assert sorted(groups.finger_bodies) == ["hub", "index"]
    assert set(groups.finger_bodies["hub"]) == {body[n] for n in ("hub", "ring", "ring_tip", "little")}
    pairs = {tuple(p) for p in groups.pairs("finger-finger")}
    assert (min(geoms_of["ring"] + geoms_of["little"]), max(geoms_of["ring"] + geoms_of["little"])) in pairs


def test_fused_keypoint_task_is_the_same_qp_as_mink_frame_tasks():
    spec = get_plugins().hands.get("leap")
    rng = np.random.default_rng(3)
    refs = [KinematicReference(spec, RetargetOptions(wrist="free", fused_tasks=f, collision=False)) for f in (True, False)]
    q = rng.uniform(refs[0].hand.lower, refs[0].hand.upper)
    kp = robot_keypoints(refs[0], q)[1] + rng.normal(0, 0.01, (21, 3))
    wrist = random_pose(rng)
    for ref in refs:
        ref.step(kp, wrist, iterations=1)
        ref.configuration.update(refs[0].configuration.data.qpos.copy())
        ref._lm = 1e-4
    (H0, c0), (H1, c1) = refs[0].objective(), refs[1].objective()
    assert np.allclose(H0, H1, rtol=1e-9, atol=1e-12) and np.allclose(c0, c1, rtol=1e-9, atol=1e-12)


def test_qp_step_is_mink_solve_ik():
    """Without collision rows our step is exactly mink's (same tasks, ConfigurationLimit and VelocityLimit for the
    step bound, damping, daqp)."""
    spec = get_plugins().hands.get("allegro")
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed", fused_tasks=False, collision=False))
    rng = np.random.default_rng(0)
    ref.step(robot_keypoints(ref, rng.uniform(ref.hand.lower, ref.hand.upper))[1], iterations=1)
    ref.objective()  # aims the position-only FrameTasks at the frames' own rotations
    limits = [mink.ConfigurationLimit(ref.model, gain=ref.options.limit_gain),
              mink.VelocityLimit(ref.model, {name: ref.options.max_step for name in spec.joints})]
    v = mink.solve_ik(ref.configuration, ref.tasks, 1.0, "daqp", damping=ref._lm, limits=limits)
    assert np.allclose(ref._qp_step(*ref.objective(), None, None), v, atol=1e-8)


def test_collision_rows_match_mj_jac():
    spec = get_plugins().hands.get("leap")
    ref = KinematicReference(spec, RetargetOptions(wrist="free"))
    ref.step(human_keypoints((0.8, 0.9, 0.9, 0.9, 0.9)), random_pose(np.random.default_rng(1)), iterations=3)
    data, model, limit = ref.configuration.data, ref.model, ref.collision
    geoms, dist, mid, normal = limit.contacts(data)
    assert len(dist) > 0
    rows = limit.rows(data, geoms, dist, mid, normal)
    j1, j2 = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for r in range(len(dist)):
        mujoco.mj_jac(model, data, j1, None, mid[r] - 0.5 * dist[r] * normal[r], model.geom_bodyid[geoms[r, 0]])
        mujoco.mj_jac(model, data, j2, None, mid[r] + 0.5 * dist[r] * normal[r], model.geom_bodyid[geoms[r, 1]])
        assert np.allclose(rows[r], normal[r] @ (j2 - j1), atol=1e-10)


def test_base_joints_from_pose_is_the_floating_base():
    spec = get_plugins().hands.get("leap")
    hand = build_hand(spec, base="floating")
    data = mujoco.MjData(hand.model)
    rng = np.random.default_rng(2)
    root = hand.model.body_rootid[hand.base_body_id]
    for _ in range(5):
        T = pose_to_matrix(random_pose(rng))
        data.qpos[hand.base_qpos_adr] = base_joints_from_pose(T, np.eye(4))
        mujoco.mj_kinematics(hand.model, data)
        assert np.allclose(data.xpos[root], T[:3, 3], atol=1e-9)
        assert np.allclose(data.xmat[root].reshape(3, 3), T[:3, :3], atol=1e-9)


# -- accuracy -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("hand", HANDS)
@pytest.mark.parametrize("wrist", ["fixed", "free", "rigid"])
def test_round_trip_random_joints_to_tips_and_back_within_1mm(hand, wrist):
    """random joint angles -> keypoint targets -> IK (cold start) -> FK: every fingertip within 1 mm; with a free
    wrist (a floating-base task, or rigid: wrist_cost=inf) the base lands on T_world_wrist · T_wrist_base."""
    spec = get_plugins().hands.get(hand)
    options = RetargetOptions(wrist="fixed" if wrist == "fixed" else "free",
                              wrist_cost=math.inf if wrist == "rigid" else 30.0, **EXACT)
    ref = KinematicReference(spec, options)
    assert ref.floating == (wrist == "free")
    rng = np.random.default_rng(7)
    tips = [r for r, kp in enumerate(spec.keypoints) if kp.human in (4, 8, 12, 16, 20)]
    assert len(tips) >= 4
    for _ in range(6):
        pts, kp = robot_keypoints(ref, rng.uniform(ref.hand.lower, ref.hand.upper))
        T_world_wrist = pose_to_matrix(random_pose(rng)) if wrist != "fixed" else np.eye(4)
        ref.reset()
        step = ref.step(kp, matrix_to_pose(T_world_wrist) if wrist != "fixed" else None)
        T = T_world_wrist @ invert(ref.T_ik_wrist0) if ref.floating else np.eye(4)  # into the IK world
        expected = pts @ T[:3, :3].T + T[:3, 3]
        error = np.linalg.norm(ref.keypoint_positions()[tips] - expected[tips], axis=1)
        assert error.max() < 1e-3, (hand, error)
        assert step.error_m < 1e-3
        if wrist != "fixed":  # the base sits where the wrist and the mount put it
            T_base = pose_to_matrix(step.base_pose)
            want = T_world_wrist @ ref.T_wrist_base
            tol = 1e-4 if wrist == "free" else 1e-9
            assert np.allclose(T_base[:3, 3], want[:3, 3], atol=tol)
            assert np.allclose(T_base[:3, :3], want[:3, :3], atol=10 * tol)
            hand_model = build_hand(spec, base="floating")  # q_base drives the floating base there
            data = mujoco.MjData(hand_model.model)
            data.qpos[hand_model.base_qpos_adr] = step.q_base
            mujoco.mj_kinematics(hand_model.model, data)
            assert np.allclose(data.xpos[hand_model.base_body_id], T_base[:3, 3], atol=1e-9)


@pytest.mark.parametrize("hand", HANDS)
def test_surface_tip_offset_puts_the_tip_points_on_the_collision_surface(hand):
    spec = get_plugins().hands.get(hand)
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed", tip_offset="surface", **EXACT))
    model, data = ref.model, ref.configuration.data
    n_tips = 0
    for (kind, i), kp in zip(ref.frames, spec.keypoints):
        if kp.human not in (4, 8, 12, 16, 20):
            continue
        assert kind == "site" and mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i).startswith("t2r_surface_")
        p = data.site_xpos[i]
        weld = model.body_weldid[model.site_bodyid[i]]
        gaps = []
        for g in range(model.ngeom):  # the registered hands' tips are capsules and spheres
            if model.body_weldid[model.geom_bodyid[g]] != weld:
                continue
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                gaps.append(abs(np.linalg.norm(p - data.geom_xpos[g]) - model.geom_size[g, 0]))
            elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
                s_ = np.clip((p - data.geom_xpos[g]) @ axis, -model.geom_size[g, 1], model.geom_size[g, 1])
                gaps.append(abs(np.linalg.norm(p - data.geom_xpos[g] - s_ * axis) - model.geom_size[g, 0]))
        assert gaps and min(gaps) < 1e-6
        n_tips += 1
    assert n_tips >= 4
    _, kp = robot_keypoints(ref, np.clip(0.3 * np.ones(ref.dof), ref.hand.lower, ref.hand.upper))
    ref.reset()
    assert ref.step(kp).error_m < 1e-3


@pytest.mark.parametrize("hand", HANDS)
def test_limits_always_respected_on_wild_targets(hand):
    rng = np.random.default_rng(11)
    retargeter = KinematicRetargeter(hand, RetargetOptions(jump_m=10.0, wrist_jump_m=10.0))
    lo, hi = retargeter.reference.hand.lower, retargeter.reference.hand.upper
    base = retargeter.reference.model.jnt_range[[retargeter.reference.model.joint(n).id for n in
                                                 ("base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz")]]
    kp0 = human_keypoints()
    for k in range(40):
        kp = kp0.copy()
        kp[1:] += rng.uniform(-0.15, 0.15, (20, 3)) * (k % 2)
        kp[[5, 9, 17]] = kp0[[5, 9, 17]]  # keep the palm (and so the checks) plausible
        wrist = np.concatenate([rng.uniform(-3, 3, 3), random_pose(rng)[3:]])  # beyond the base's slide range
        target = retargeter.push(frame(kp, t=k / 30, wrist=wrist))
        assert np.all(target.q >= lo - 1e-12) and np.all(target.q <= hi + 1e-12)
        assert np.all(target.q_base >= base[:, 0] - 1e-12) and np.all(target.q_base <= base[:, 1] + 1e-12)


# -- smoothness ---------------------------------------------------------------------------------------
def _tip_positions(hand: str, q: np.ndarray) -> np.ndarray:
    """(T, 4, 3) [m] fingertip sites of the plain hand model at joints q (T, dof)."""
    spec = get_plugins().hands.get(hand)
    model = build_hand(spec)
    data = mujoco.MjData(model.model)
    rows = [i for kp, i in zip(spec.keypoints, model.keypoint_ids) if kp.human in (4, 8, 12, 16, 20)]
    out = []
    for qk in q:
        model.set_q(data, qk)
        mujoco.mj_kinematics(model.model, data)
        out.append(data.site_xpos[rows].copy())
    return np.array(out)


def _jerk(q: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.diff(q, n=2, axis=0) ** 2)))


def test_lowpass_smooths_noisy_input_without_amplifying_the_noise():
    rate, T = 90.0, 270
    t = np.arange(T) / rate
    curl = 0.45 + 0.25 * np.sin(2 * np.pi * 0.5 * t[:, None] + np.arange(5))
    clean = np.array([human_keypoints(c) for c in curl])
    noise = 0.002  # [m] per coordinate, a typical optical tracker's jitter
    noisy = clean + np.random.default_rng(0).normal(0, noise, clean.shape) * (np.arange(21) > 0)[None, :, None]
    run = {}
    for name, kp, cutoff in (("clean", clean, 0.0), ("raw", noisy, 0.0), ("lowpass", noisy, 6.0)):
        result = retarget_keypoints("leap", kp, t=t, options=RetargetOptions(lowpass_cutoff_hz=cutoff, wrist="fixed"))
        assert (result.status == "ok").all()
        run[name] = result.q
    assert _jerk(run["lowpass"]) < 0.4 * _jerk(run["raw"])
    # the IK does not amplify the noise: the robot fingertips scatter about the clean run's by the scaled noise
    tips = {name: _tip_positions("leap", q) for name, q in run.items()}
    scatter = np.sqrt(np.mean(np.sum((tips["raw"] - tips["clean"]) ** 2, axis=-1)))
    assert scatter < 3 * math.sqrt(3) * noise * 1.25
    assert np.sqrt(np.mean(np.sum((tips["lowpass"] - tips["clean"]) ** 2, axis=-1))) < scatter
    assert _jerk(run["clean"]) < _jerk(run["raw"])


# -- collisions ---------------------------------------------------------------------------------------
def _finger_penetration(spec, q: np.ndarray) -> float:
    """Deepest penetration [m] between different fingers on the plain hand model (not the IK's)."""
    hand = build_hand(spec)
    data = mujoco.MjData(hand.model)
    hand.set_q(data, q)
    mujoco.mj_kinematics(hand.model, data)
    pairs = collision_groups(hand.model, hand.base_body_id).pairs("finger-finger")
    return float(penetration_depths(hand.model, data, pairs).max())


def test_collision_avoidance_removes_crossing_fingers():
    """Targets that make the index and middle fingertips cross: without avoidance the fingers penetrate, with it
    they do not."""
    spec = get_plugins().hands.get("leap")
    probe = KinematicReference(spec, RetargetOptions(wrist="fixed", **EXACT))
    q = np.zeros(16)
    names = list(spec.joints)
    q[names.index("1")] = q[names.index("5")] = 0.5        # index and middle MCPs half flexed
    q[names.index("0")], q[names.index("4")] = 0.5, -0.5   # abducted into each other
    assert _finger_penetration(spec, q) > 0.005
    kp = robot_keypoints(probe, q)[1]
    depth = {}
    for collide in (False, True):
        ref = KinematicReference(spec, RetargetOptions(wrist="fixed", **{**EXACT, "collision": collide}))
        for k in range(20):  # from the open hand towards the crossing over a few frames
            a = min(1.0, (k + 1) / 10)
            ref.step((1 - a) * robot_keypoints(probe, np.zeros(16))[1] + a * kp)
        depth[collide] = _finger_penetration(spec, ref.step(kp).q)
    assert depth[False] > 0.003
    assert depth[True] < 2e-4


def _box_object(size=(0.03, 0.03, 0.03)) -> mujoco.MjSpec:
    obj = mujoco.MjSpec()
    body = obj.worldbody.add_body(name="box")
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(size))
    return obj


def test_object_is_not_penetrated():
    spec = get_plugins().hands.get("leap")
    kp = human_keypoints((0.3, 0.3, 0.3, 0.3, 0.3))
    T_world_wrist = pose_to_matrix([0.2, -0.1, 0.4, 1, 0, 0, 0])
    targets, _ = KinematicReference(spec, RetargetOptions(wrist="fixed")).targets_operator(kp)
    centre = 0.5 * (targets[1] + targets[2])  # the box sits where the index and middle fingertips want to be
    T_world_obj = T_world_wrist @ pose_to_matrix([*centre, 1, 0, 0, 0])
    depth = {}
    for with_object in (False, True):
        r = KinematicRetargeter(spec, RetargetOptions(wrist="free"), obstacle=_box_object() if with_object else None)
        for k in range(15):
            target = r.push(frame(kp, t=k / 30, wrist=matrix_to_pose(T_world_wrist),
                                  object_pose=matrix_to_pose(T_world_obj) if with_object else None))
        depth[with_object] = _hand_in_box(spec, target, T_world_obj)
    assert depth[False] > 0.005
    assert depth[True] < 1e-3


def _hand_in_box(spec, target: RobotTarget, T_world_obj: np.ndarray, half: float = 0.03) -> float:
    """Deepest penetration [m] of any hand collision geom into the box, by mj_geomDistance on a joint scene."""
    from t2r_toolkit.hands.model import hand_mjspec

    scene = hand_mjspec(spec, base="floating")
    body = scene.worldbody.add_body(name="box", pos=T_world_obj[:3, 3].tolist(),
                                    quat=matrix_to_pose(T_world_obj)[3:].tolist())
    body.add_geom(name="box_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half] * 3)
    model = scene.compile()
    data = mujoco.MjData(model)
    hand = build_hand(spec, base="floating")
    data.qpos[:] = 0
    data.qpos[hand.base_qpos_adr] = target.q_base
    data.qpos[hand.qpos_adr] = target.q
    mujoco.mj_kinematics(model, data)
    box = model.geom("box_geom").id
    pairs = np.array([(g, box) for g in range(model.ngeom) if g != box and model.geom_contype[g]])
    return float(penetration_depths(model, data, pairs).max())


# -- contact targets -----------------------------------------------------------------------------------
def test_object_surface_gives_nearest_points_distances_and_normals():
    surface = ObjectSurface(_box_object((0.03, 0.02, 0.01)))
    point, distance, normal = surface.nearest(np.array([0.05, 0.0, 0.0]), 0.1)
    np.testing.assert_allclose(point, [0.03, 0, 0], atol=1e-6)
    assert distance == pytest.approx(0.02, abs=1e-6)
    np.testing.assert_allclose(normal, [1, 0, 0], atol=1e-6)
    point, distance, normal = surface.nearest(np.array([0.0, 0.015, 0.0]), 0.1)  # inside, 5 mm below the +y face
    np.testing.assert_allclose(point, [0, 0.02, 0], atol=1e-6)
    assert distance == pytest.approx(-0.005, abs=1e-6)
    np.testing.assert_allclose(normal, [0, 1, 0], atol=1e-6)
    assert surface.nearest(np.array([0.0, 0.0, 0.2]), 0.05) is None


def test_contact_targets_put_a_touching_fingertip_into_the_object_at_the_humans_contact():
    spec = get_plugins().hands.get("leap")
    kp = human_keypoints((0.5, 0.5, 0.2, 0.2, 0.2))
    half, gap = 0.012, 0.005
    side = (kp[8] - kp[7]) / np.linalg.norm(kp[8] - kp[7])  # the human index points at a face of the box, 5 mm off
    centre = kp[8] + side * (half + gap)
    x = side
    y = np.cross([0.0, 0.0, 1.0], x)
    y /= np.linalg.norm(y)
    R = np.column_stack([x, y, np.cross(x, y)])  # the box's -x face towards the tip
    T_obj = np.eye(4)
    T_obj[:3, :3], T_obj[:3, 3] = R, centre
    obj = matrix_to_pose(T_obj)
    plain = KinematicRetargeter(spec, RetargetOptions(wrist="fixed", tip_offset="surface", lowpass_cutoff_hz=0))
    opts = RetargetOptions(wrist="fixed", tip_offset="surface", lowpass_cutoff_hz=0, contact_targets=True)
    box = _box_object((half,) * 3)
    r = KinematicRetargeter(spec, opts, obstacle=box)
    for k in range(10):
        plain.push(frame(kp, t=k / 30))
        target = r.push(frame(kp, t=k / 30, object_pose=obj))
    ref = r.reference
    index = next(row for row, human, _ in ref._contact_rows if human == 8)
    goal = kp[8] + side * (gap + opts.contact_squeeze_m)  # on that face, 10 mm inside
    goal_ik = ref.T_ik_wrist0[:3, :3] @ goal + ref.T_ik_wrist0[:3, 3]
    np.testing.assert_allclose(ref._targets[index], goal_ik, atol=1e-6)
    assert "contact:index" in target.flags
    # the fingertip's link goes in (pressed: a position-controlled finger pushes on the face) ...
    surface, T_ik_obj = ObjectSurface(box), ref.T_ik_wrist0 @ T_obj
    tip_obj = invert(T_ik_obj) @ np.r_[ref.keypoint_positions()[index], 1.0]
    assert surface.nearest(tip_obj[:3], 0.05)[1] < -0.003
    assert np.linalg.norm(ref.keypoint_positions()[index] - goal_ik) < 0.008
    # ... the rest of the hand keeps out of the object (a held object would shove a finger caught in it)
    data = ref.configuration.data
    mujoco.mj_kinematics(ref.model, data)
    last = set(ref._last_links["index"].tolist())
    objects = ref._object_geoms.tolist()
    pairs = np.array([(g, o) for g in range(ref.model.ngeom) if ref.model.geom_contype[g] and g not in last
                      and g not in objects for o in objects])
    assert penetration_depths(ref.model, data, pairs).max() < 1e-3
    # the plain reference scales the same tip 1.25x about the wrist: centimetres from the object
    assert np.linalg.norm(plain.reference.keypoint_positions()[index] - goal_ik) > 0.02
    far = [row for row, human, _ in ref._contact_rows if human in (16, 20)]
    np.testing.assert_allclose(ref._targets[far], plain.reference._targets[far], atol=1e-9)


def test_contact_targets_need_the_surface_offset_and_an_object():
    with pytest.raises(OptionsError, match="tip_offset='surface'"):
        RetargetOptions(contact_targets=True)
    with pytest.raises(T2RError, match="contact_targets need the object"):
        KinematicRetargeter("leap", RetargetOptions(tip_offset="surface", contact_targets=True))
    with pytest.raises(OptionsError, match="contact_open_m"):
        RetargetOptions(tip_offset="surface", contact_targets=True, contact_open_m=0.01)


# -- pinch ---------------------------------------------------------------------------------------------
def test_pinch_projection_brings_the_tips_together():
    kp = human_keypoints((1.0, 0.8, 0.0, 0.0, 0.0))
    u = (kp[4] - kp[8]) / np.linalg.norm(kp[4] - kp[8])
    kp[4] = kp[8] + 0.02 * u  # the human thumb tip 2 cm from the index tip: a pinch
    gaps = {}
    for pinch in (False, True):
        r = KinematicRetargeter("leap", RetargetOptions(wrist="fixed", pinch=pinch, lowpass_cutoff_hz=0))
        target = r.push(frame(kp))
        pos = r.reference.keypoint_positions()
        gaps[pinch] = float(np.linalg.norm(pos[0] - pos[1]))  # thumb tip, index tip (hand-file order)
        assert ("pinch:index" in target.flags) == pinch
    assert gaps[False] > 0.02  # 2 cm scaled, minus what the thumb cannot reach
    assert gaps[True] < 0.01  # closed onto each other; the tip pads' collision keeps them apart


# -- bad input ----------------------------------------------------------------------------------------
def test_missing_keypoints_hold_the_last_output_then_reject():
    r = KinematicRetargeter("leap", RetargetOptions(wrist="fixed", max_held=3))
    first = r.push(frame(human_keypoints((0.3,) * 5), t=0.0))
    lost = human_keypoints()
    lost[8] = np.nan  # the index tip, which the hand file uses
    held = [r.push(frame(lost, t=(k + 1) / 30)) for k in range(5)]
    assert [h.status for h in held] == ["held", "held", "held", "rejected", "rejected"]
    assert all(np.array_equal(h.q, first.q) for h in held)
    assert "missing keypoints (8)" in held[0].reason
    back = r.push(frame(human_keypoints((0.35,) * 5), t=0.3))
    assert back.status == "ok" and not np.array_equal(back.q, first.q)
    unused = human_keypoints((0.35,) * 5)
    unused[20] = np.nan  # the little fingertip: LEAP has no little finger
    assert r.push(frame(unused, t=0.33)).status == "ok"


def test_a_jump_is_held_then_accepted_as_a_reacquisition():
    r = KinematicRetargeter("leap", RetargetOptions(wrist="fixed", max_held=2))
    r.push(frame(human_keypoints((0.1,) * 5), t=0.0))
    far = human_keypoints((1.0,) * 5)  # the fist: tips move ~0.1 m in one frame
    statuses = [r.push(frame(far, t=(k + 1) / 30)).status for k in range(4)]
    assert statuses == ["held", "held", "reacquired", "ok"]


def test_wrist_jump_is_held():
    r = KinematicRetargeter("leap", RetargetOptions(wrist="free"))
    kp = human_keypoints()
    r.push(frame(kp, wrist=[0, 0, 0, 1, 0, 0, 0]))
    target = r.push(frame(kp, t=0.03, wrist=[0.5, 0, 0, 1, 0, 0, 0]))
    assert target.status == "held" and "wrist jump of 0.500 m" in target.reason


def test_millimetres_are_rejected_with_the_fix():
    r = KinematicRetargeter("leap", RetargetOptions(wrist="fixed"))
    with pytest.raises(KeypointError, match=r"look like millimetres; divide them by 1000"):
        r.push(frame(human_keypoints() * 1000))
    with pytest.raises(KeypointError, match="centimetres; divide them by 100"):
        retarget_keypoints("leap", np.stack([human_keypoints() * 100] * 3))


def test_a_left_hand_on_a_right_robot_is_rejected():
    left = human_keypoints((0.3,) * 5, side="left")
    assert chirality(left) < -0.9 < 0.9 < chirality(human_keypoints())
    r = KinematicRetargeter("leap", RetargetOptions(wrist="fixed"))
    with pytest.raises(KeypointError, match="left hand.*'leap_right' is a right hand"):
        r.push(frame(left))
    with pytest.raises(KeypointError, match="labelled 'left'"):
        r.push(frame(human_keypoints(), side="left"))


def test_keypoints_not_in_the_operator_frame_are_rejected():
    with pytest.raises(KeypointError, match="keypoint 0 \\(the wrist\\) is 0.500 m from the origin"):
        retarget_keypoints("leap", np.stack([human_keypoints() + [0.5, 0, 0]] * 2))


def test_all_nan_and_wrong_shapes_are_rejected():
    with pytest.raises(KeypointError, match="no frame has the keypoints 'leap_right' needs"):
        retarget_keypoints("leap", np.full((4, 21, 3), np.nan))
    no_little = np.stack([human_keypoints()] * 3)
    no_little[:, 18:] = np.nan  # a tracker without the little finger: LEAP does not need it
    assert (retarget_keypoints("leap", no_little, options=RetargetOptions(wrist="fixed")).status == "ok").all()
    with pytest.raises(KeypointError, match=r"shape \(T, 21, 3\), got \(4, 20, 3\)"):
        retarget_keypoints("leap", np.zeros((4, 20, 3)))
    with pytest.raises(KeypointError, match=r"wrist poses: expected shape \(2, 7\)"):
        retarget_keypoints("leap", np.stack([human_keypoints()] * 2), wrist=np.zeros((2, 6)))


# -- the streaming and batch APIs ---------------------------------------------------------------------
def test_registered_and_streaming():
    from t2r_toolkit.retarget.registry import build_retargeter

    built = build_retargeter("kinematic", get_plugins().hands.get("allegro"))
    assert isinstance(built, KinematicRetargeter) and isinstance(built, Retargeter) and built.needs == Needs()
    r = KinematicRetargeter("allegro", RetargetOptions(wrist="free"))
    target = r.push(frame(human_keypoints((0.2,) * 5), wrist=[0.1, 0.2, 0.3, 1, 0, 0, 0]))
    assert target.q.shape == (16,) and target.base_pose.shape == (7,) and target.q_base.shape == (6,)
    assert set(target.timing) == {"total_ms", "ik_ms", "iterations"} and target.timing["iterations"] >= 1
    assert target.status == "ok" and math.isfinite(target.error_m)
    fixed = KinematicRetargeter("allegro", RetargetOptions(wrist="fixed")).push(frame(human_keypoints()))
    assert fixed.base_pose is None and fixed.q_base is None


def test_retarget_demo_reads_the_hand_streams(tmp_path):
    from t2r_toolkit.demo.format import DemoWriter

    path = tmp_path / "demo.mcap"
    with DemoWriter(path) as out:
        for k in range(30):
            kp = human_keypoints((0.2 + 0.01 * k,) * 5)
            out.write_frame(frame(kp, t=100 + k / 30, wrist=[0.1 * k / 30, 0, 0.3, 1, 0, 0, 0]).hand)
    result = retarget_demo(path, "leap")
    assert result.q.shape == (30, 16) and result.base_pose.shape == (30, 7)
    assert np.allclose(result.t, 100 + np.arange(30) / 30)
    assert (result.status == "ok").all()
    saved = result.save(tmp_path / "out.npz")
    with np.load(saved) as z:
        assert z["q"].shape == (30, 16) and z["base_pose"].shape == (30, 7) and list(z["joints"]) == list(result.joints)


def test_distances_and_penetration_measure():
    spec = get_plugins().hands.get("leap")
    hand = build_hand(spec)
    data = mujoco.MjData(hand.model)
    mujoco.mj_kinematics(hand.model, data)
    pairs = collision_groups(hand.model, hand.base_body_id).pairs("finger-finger")
    d = pair_distances(hand.model, data, pairs, 0.05)
    assert d.min() > 0.002  # the open hand: fingers apart
    assert penetration_depths(hand.model, data, pairs).max() == 0.0
    assert isinstance(ContactAvoidanceLimit, type)

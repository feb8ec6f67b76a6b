"""The simulated Juqiao glove: slot geometry vs the region layouts, force distribution, counts, grasp patterns."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from t2r_toolkit.errors import ConfigError, T2RError, UnknownNameError
from t2r_toolkit.sensors.layout import load_layout
from t2r_toolkit.sim.scene import new_scene
from t2r_toolkit.synth.human import (
    FINGERS,
    GRASPS,
    JOINT_NAMES,
    GloveNoise,
    GloveReader,
    GraspCloser,
    HumanHandParams,
    attach_human_hand,
    build_human_hand,
    grasp,
    load_glove,
    to_counts,
)
from t2r_toolkit.synth.human.glove import DEFAULT_GLOVE

LAYOUTS = Path(__file__).resolve().parents[3] / "t2r_toolkit" / "sensors" / "layouts"
SIDES = ("right", "left")


def _layout(side):
    return load_layout(LAYOUTS / f"juqiao_{side}.toml")


def _region_of(layout) -> dict[int, str]:
    """1-based slot -> its region or auxiliary set."""
    out = {int(i) + 1: name for name, idx in layout.slot_index.items() for i in idx}
    out.update({int(i) + 1: name for name, idx in layout.auxiliary_index.items() for i in idx})
    return out


# -- the glove geometry ----------------------------------------------------------------------------
def test_left_glove_is_the_mirrored_right_glove():
    glove = load_glove()
    right, left = glove.sides["right"], glove.sides["left"]
    for finger in FINGERS:
        np.testing.assert_array_equal(left.fingers[finger], 257 - right.fingers[finger])
    for r_row, l_row in zip(right.palm, left.palm):
        np.testing.assert_array_equal(l_row, 257 - r_row)
    np.testing.assert_array_equal(left.bend, 257 - right.bend)
    assert [len(r) for r in right.palm] == [12, 15, 15, 15, 15]
    assert len(right.real_slots) == 137


def test_glove_file_that_disagrees_with_the_layout_fails_with_the_field(tmp_path):
    text = DEFAULT_GLOVE.read_text()
    bad = tmp_path / "bad_glove.toml"
    bad.write_text(text.replace("index = [[237, 236, 235], [253, 252, 251]", "index = [[237, 236, 235], [253, 252, 250]")
                   .replace("\n[layouts]", "\n[layouts]\nmiddle = 'x.toml'"))
    with pytest.raises(ConfigError) as err:
        load_glove(bad)
    assert "bad_glove.toml: layouts.middle: unknown key; expected one of: right, left" in str(err.value)
    bad.write_text(text.replace("index = [[237, 236, 235], [253, 252, 251]", "index = [[237, 236, 235], [253, 252, 250]"))
    with pytest.raises(T2RError, match=r"bad_glove.toml: right.fingers.index: rows 1-2 .* not juqiao_right.toml's region T2"):
        load_glove(bad)


@pytest.mark.parametrize("side", SIDES)
def test_taxel_sites_map_to_the_layout_regions(side):
    model, hand = build_human_hand(side=side)
    layout = _layout(side)
    region = _region_of(layout)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for k, finger in enumerate(FINGERS):
        on = [t for t in hand.taxels if t.part == finger]
        assert len(on) == 12
        # every taxel on a finger's distal phalanx reads into that finger's fingertip region
        distal = [t for t in on if t.body == f"{finger}_distal"]
        assert distal and all(region[t.slot] == f"T{k + 1}" for t in distal)
        assert all(region[t.slot] == (f"T{k + 1}" if t.row <= 2 else f"{finger}_proximal") for t in on)
    body = {i: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(b)) for i, b in enumerate(hand.taxel_body_ids)}
    assert all(body[i] == "human/" + t.body for i, t in enumerate(hand.taxels))
    # palm taxels: P1-P4 are the quadrants of the grid as it lies on the hand
    T = hand.operator_frame(data)
    pos = (data.site_xpos[hand.taxel_site_ids] - T[:3, 3]) @ T[:3, :3]
    thumbward = 1.0 if side == "right" else -1.0  # +y is the thumb side of a right hand only
    palm = {name: pos[[i for i, t in enumerate(hand.taxels) if t.part == "palm" and region[t.slot] == name]]
            for name in ("P1", "P2", "P3", "P4")}
    for i, t in enumerate(hand.taxels):  # finger columns run thumb side first, as the palm rows do
        if t.part in FINGERS[1:] and t.col == 1:
            j = next(j for j, u in enumerate(hand.taxels) if (u.part, u.row, u.col) == (t.part, t.row, 3))
            assert (pos[i, 1] - pos[j, 1]) * thumbward > 0.005
    assert sum(len(v) for v in palm.values()) == 72
    assert [len(palm[p]) for p in ("P1", "P2", "P3", "P4")] == [22, 20, 16, 14]
    assert min(np.r_[palm["P1"][:, 2], palm["P2"][:, 2]]) > max(np.r_[palm["P3"][:, 2], palm["P4"][:, 2]])
    for thumb_side, little_side in (("P1", "P2"), ("P3", "P4")):
        for z in np.unique(np.round(palm[thumb_side][:, 2], 6)):
            a = palm[thumb_side][np.isclose(palm[thumb_side][:, 2], z)][:, 1] * thumbward
            b = palm[little_side][np.isclose(palm[little_side][:, 2], z)][:, 1] * thumbward
            assert a.min() > b.max()


# -- contact -> taxel force --------------------------------------------------------------------
def _probe_scene(side, cone=None):
    scene = new_scene()
    if cone is not None:
        scene.option.cone = cone
    hand = attach_human_hand(scene, HumanHandParams(), side=side, pos=(0, 0, 0.3))
    probe = scene.worldbody.add_body(name="probe", mocap=True, pos=[0.3, 0, 0.3])
    probe.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.008, 0, 0])
    model = scene.compile()
    hand = hand.bind(model)
    data = mujoco.MjData(model)
    hand.set_base(data, hand.T_world_mount)
    mujoco.mj_forward(model, data)
    return model, hand, data


def _press(model, hand, data, body, local, depth=0.004, steps=250):
    """Push the probe ``depth`` into the skin at ``local`` (body frame) along the skin normal."""
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "human/" + body)
    R = data.xmat[b].reshape(3, 3)
    normal = R @ (np.array([local[0], local[1], 0.0]) / np.hypot(local[0], local[1]))
    data.mocap_pos[0] = data.xpos[b] + R @ np.asarray(local) + normal * (0.008 - depth)
    for _ in range(steps):
        mujoco.mj_step(model, data)


@pytest.mark.parametrize("side", SIDES)
def test_sphere_on_the_index_fingertip_lights_t2_only(side):
    model, hand, data = _probe_scene(side)
    reader = GloveReader(hand)
    p = hand.params
    _press(model, hand, data, "index_distal", [p.finger_radii[0][2], 0.0, 0.6 * p.finger_lengths[0][2]], depth=0.01)
    force = reader.forces(data)
    layout = _layout(side)
    t2 = np.zeros(256, bool)
    t2[layout.slot_index["T2"]] = True
    assert force[t2].max() > 0.3
    assert np.all(force[~t2] == 0.0)
    # force is conserved: the taxels share exactly the contact's normal force
    normal = np.zeros(6)
    total = 0.0
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, normal)
        total += normal[0]
    assert force.sum() == pytest.approx(total, rel=1e-9) and total > 0.2
    noise = GloveNoise.sample(reader, np.random.default_rng(0))
    frame = reader.read(data, np.random.default_rng(1), noise)
    contact = layout.region_values(frame.astype(float), noise.baseline) > 4.0
    assert contact.tolist() == [False, True] + [False] * 7


def test_a_contact_with_the_side_of_the_finger_lands_on_the_side_column_and_fades_beyond_it():
    """The person's finger roll (`GloveReader.side_roll`): the same pad contact, read as the rolled finger feels it."""
    model, hand, data = _probe_scene("right")
    reader = GloveReader(hand)
    p = hand.params
    _press(model, hand, data, "index_distal", [p.finger_radii[0][2], 0.0, 0.6 * p.finger_lengths[0][2]], depth=0.01)
    layout = _layout("right")
    t2 = layout.slot_index["T2"]
    total = reader.contacts(data)[1].sum()
    cols = {c: [t.slot - 1 for t in hand.taxels if t.part == "index" and t.row <= 2 and t.col == c] for c in (1, 2, 3)}
    pad = reader.forces(data)
    assert pad[t2].sum() == pytest.approx(total) and pad[cols[2]].sum() > pad[cols[1]].sum()
    reader.side_roll[FINGERS.index("index")] = np.radians(45.0)  # just past the side column (35 deg)
    side = reader.forces(data)
    assert side[t2].sum() > 0.75 * total  # still felt, on one side column
    assert max(side[cols[1]].sum(), side[cols[3]].sum()) > 1.3 * side[cols[2]].sum()  # the side column reads most
    reader.side_roll[FINGERS.index("index")] = np.radians(90.0)  # on the side of the finger: no taxel under it
    far = reader.forces(data)
    assert far[t2].sum() < 0.05 * total
    frame = reader.read(data, np.random.default_rng(1), GloveNoise.none(reader))
    assert not (layout.region_values(frame.astype(float)) > 4.0)[1]  # T2 reads no contact
    assert reader.contacts(data)[1].sum() == pytest.approx(total)  # the physics is unchanged: only the reading


@pytest.mark.parametrize("cone", [mujoco.mjtCone.mjCONE_ELLIPTIC, mujoco.mjtCone.mjCONE_PYRAMIDAL])
def test_kernel_conserves_force_of_several_contacts(cone):
    model, hand, data = _probe_scene("right", cone)
    reader = GloveReader(hand)
    p = hand.params
    # press the palm near the middle of the grid: several box-sphere contacts over time
    b = hand.palm_body_id
    data.mocap_pos[0] = data.xpos[b] + [p.palm_thickness / 2 + 0.008 - 0.003, -0.005, 0.05]
    for _ in range(200):
        mujoco.mj_step(model, data)
    _, force, _, _ = reader.contacts(data)
    expect = []
    f6 = np.zeros(6)
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, f6)
        expect.append(f6[0])
    np.testing.assert_allclose(np.sort(force), np.sort(expect), rtol=1e-9, atol=1e-12)
    taxel = reader.taxel_forces(data)
    assert taxel.sum() == pytest.approx(force.sum(), rel=1e-9) and force.sum() > 1.0
    assert (taxel > 0).sum() >= 4  # spread by the kernel over neighbouring taxels
    on = np.array([t.part == "palm" for t in hand.taxels])
    assert taxel[~on].sum() == 0.0


def test_back_of_the_finger_is_not_sensed():
    model, hand, data = _probe_scene("right")
    reader = GloveReader(hand)
    p = hand.params
    _press(model, hand, data, "index_middle", [-p.finger_radii[0][1], 0.0, 0.5 * p.finger_lengths[0][1]])
    assert data.ncon > 0 and reader.contacts(data)[1].sum() > 0.05
    assert reader.forces(data).sum() == 0.0


# -- counts ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reader():
    _, hand = build_human_hand()
    return GloveReader(hand)


def test_counts_baseline_noise_saturation_and_unused_slots(reader):
    rng = np.random.default_rng(0)
    noise = GloveNoise.sample(reader, rng)
    real = reader.real
    assert real.sum() == 137 and np.all(noise.baseline[~real] == 0)
    assert 0 <= noise.baseline[real].min() and noise.baseline[real].max() <= 3.0
    npc = reader.sensing.newton_per_count
    rest = np.stack([to_counts(np.zeros(256), rng, noise, newton_per_count=npc) for _ in range(2000)])
    assert rest.dtype == np.uint8 and np.all(rest[:, ~real] == 0)
    mean, std = rest[:, real].astype(float).mean(0), rest[:, real].astype(float).std(0)
    loaded = noise.baseline[real] > 2.5  # well above 0, where clipping does not bias the mean
    np.testing.assert_allclose(mean[loaded], noise.baseline[real][loaded], atol=0.15)
    assert np.median(std[loaded]) == pytest.approx(np.hypot(noise.sigma, 1 / np.sqrt(12)), rel=0.15)
    force = np.zeros(256)
    force[real] = 170 * npc  # 0xAA is just a reading
    ideal = GloveNoise.none(reader)
    assert np.all(to_counts(force, rng, ideal, newton_per_count=npc)[real] == 0xAA)
    force[real] = 1000.0
    big = to_counts(force + 1.0, rng, noise, newton_per_count=npc)
    assert np.all(big[real] == 255) and np.all(big[~real] == 0)


def test_bend_sensors_follow_finger_flexion():
    model, hand = build_human_hand()
    reader = GloveReader(hand)
    data = mujoco.MjData(model)
    q = np.zeros(20)
    q[JOINT_NAMES.index("ring_mcp_flex")], q[JOINT_NAMES.index("ring_pip")] = 1.0, 1.0
    hand.set_q(data, hand.coupled(q))
    mujoco.mj_forward(model, data)
    s = reader.sensing
    np.testing.assert_allclose(reader.bend(data), [s.bend_rest_counts] * 3 + [s.bend_rest_counts + s.bend_counts_per_rad * 2.7,
                                                                               s.bend_rest_counts])
    frame = reader.read(data, np.random.default_rng(0), GloveNoise.none(reader))
    assert frame[hand.bend_slots[3] - 1] > frame[hand.bend_slots[2] - 1] + 50


# -- grasps make different tactile patterns --------------------------------------------------------
def _grasp(style_name, build_object, side="right", steps=900):
    """Close ``style_name`` around a fixed object; returns the glove's region values (baseline-subtracted).

    ``build_object(scene, hand, data)`` adds the object (the hand is bound to a model compiled without it) and
    returns where the arm then holds the wrist (``T_world_wrist``), or None to stay at the mount."""
    style = GRASPS[style_name]
    scene = new_scene()
    hand = attach_human_hand(scene, HumanHandParams(), side=side, pos=(0, 0, 0.3))
    model0 = scene.compile()
    T_wrist = build_object(scene, hand.bind(model0), mujoco.MjData(model0))
    model = scene.compile()
    hand = hand.bind(model)
    data = mujoco.MjData(model)
    hand.set_base(data, hand.T_world_mount)
    hand.set_q(data, hand.coupled(style.preshape))
    hand.set_targets(data, style.preshape, base=None if T_wrist is None else hand.base_q(T_wrist))
    reader = GloveReader(hand)
    closer = GraspCloser(style)
    for i in range(steps):
        if i % 5 == 0:  # the glove's 100 Hz
            hand.set_targets(data, closer.update(reader.tip_forces(data), 0.01))
        mujoco.mj_step(model, data)
    rng = np.random.default_rng(0)
    noise = GloveNoise.sample(reader, rng)
    frame = reader.read(data, rng, noise)
    layout = _layout(side)
    return dict(zip(layout.region_names, layout.region_values(frame.astype(float), noise.baseline)))


def _cylinder_across_the_palm(scene, hand, data):
    """A fixed handle (r 20 mm) across the palm, 4 mm off it; the arm then pushes the palm 2 mm onto it."""
    p, radius = hand.params, 0.02
    sign = 1.0 if hand.side == "right" else -1.0
    at = np.array([p.palm_thickness / 2 + radius + 0.004, -0.012 * sign, 0.074 + 0.3])
    scene.worldbody.add_body(name="handle", pos=list(at), quat=[0.70710678, 0.70710678, 0, 0]).add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[radius, 0.045, 0])
    T = hand.T_world_mount.copy()
    T[0, 3] += 0.006
    return T


def _box_between_the_pads(style_name):
    """A builder of a fixed 16 mm cube where the thumb pad meets the other fingers' pads as the style closes."""

    def build(scene, hand, data):
        style, p = GRASPS[style_name], hand.params
        best = (np.inf, None)
        for alpha in np.linspace(0, 1, 51):
            hand.set_q(data, hand.coupled(style.close(alpha)))
            mujoco.mj_kinematics(hand.model, data)
            pads = {}
            for f in style.fingers:
                k = FINGERS.index(f)
                r, L = (p.thumb_radii[2], p.thumb_lengths[2]) if k == 0 else (p.finger_radii[k - 1][2],
                                                                              p.finger_lengths[k - 1][2])
                b = mujoco.mj_name2id(hand.model, mujoco.mjtObj.mjOBJ_BODY, f"human/{f}_distal")
                pads[f] = data.xpos[b] + data.xmat[b].reshape(3, 3) @ [r, 0, 0.62 * L]
            others = np.mean([v for f, v in pads.items() if f != "thumb"], axis=0)
            gap = np.linalg.norm(pads["thumb"] - others)
            if gap < best[0]:
                best = (gap, (pads["thumb"] + others) / 2)
        scene.worldbody.add_body(name="box", pos=list(best[1])).add_geom(type=mujoco.mjtGeom.mjGEOM_BOX,
                                                                          size=[0.008, 0.008, 0.008])

    return build


@pytest.mark.parametrize("side", SIDES)
def test_power_grasp_lights_the_palm_and_a_pinch_does_not(side):
    power = _grasp("power", _cylinder_across_the_palm, side)
    pinch = _grasp("pinch", _box_between_the_pads("pinch"), side)
    palm = ("P1", "P2", "P3", "P4")
    palm_threshold, tip_threshold = 6.0, 4.0  # the layouts' default thresholds [counts]
    assert max(power[p] for p in palm) > palm_threshold
    assert all(power[f"T{k}"] > tip_threshold for k in range(2, 6))  # the four fingers wrap the handle
    assert all(pinch[p] < palm_threshold for p in palm)
    assert pinch["T1"] > tip_threshold and pinch["T2"] > tip_threshold
    assert all(pinch[t] < tip_threshold for t in ("T3", "T4", "T5"))


def test_tripod_lights_three_fingertips_and_no_palm():
    tripod = _grasp("tripod", _box_between_the_pads("tripod"))
    assert all(tripod[t] > 4.0 for t in ("T1", "T2", "T3"))
    assert all(tripod[t] < 4.0 for t in ("T4", "T5")) and all(tripod[p] < 6.0 for p in ("P1", "P2", "P3", "P4"))


def test_grasp_styles_close_from_preshape_to_closed():
    for style in GRASPS.values():
        np.testing.assert_allclose(style.close(0.0), style.preshape)
        np.testing.assert_allclose(style.close(1.0), style.closed)
        np.testing.assert_allclose(style.approach(0.0), style.open)
        # fingers that do not take part hold their preshape whatever their alpha
        still = ~style.finger_mask
        alpha = np.where(style.finger_mask, 0.5, 1.0)
        q = style.close(alpha)
        idle = [i for i, n in enumerate(JOINT_NAMES) if still[FINGERS.index(n.split("_")[0])]]
        np.testing.assert_allclose(q[idle], style.closed[idle])
    assert GRASPS["power"].palm and not GRASPS["pinch"].palm
    assert GRASPS["pinch"].fingers == ("thumb", "index")
    with pytest.raises(UnknownNameError, match="no grasp style named 'fist'; registered: lateral, pinch, power"):
        grasp("fist")

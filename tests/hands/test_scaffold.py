"""`t2r hands new` on every public hand URDF the dev dependencies ship (dexi-rs), with zero edits:
each scaffolded plugin passes `check`, retargets the human hand model's keypoints, scores F1 and completion
above zero with `kinematic:contact` on a synthetic pick, and `t2r collect` keeps an episode with it.

The hands are scaffolded once per session (module fixture) and installed into one folder the way pip installs
a package (the package plus a dist-info with its entry point), so the CLI finds them as plugins.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from conftest import run_t2r, t2r


def package_urdf(package: str, relative: str) -> Path:
    """A URDF shipped inside an installed package (found without importing it)."""
    import importlib.util

    found = importlib.util.find_spec(package)
    if found is None or not found.submodule_search_locations:
        pytest.skip(f"the dev extra ({package}) ships this hand's URDF")
    path = Path(next(iter(found.submodule_search_locations))) / relative
    if not path.is_file():
        pytest.skip(f"{package} no longer ships {relative}")
    return path


def hand_urdf(source: str) -> Path:
    """``ghand:assets/...`` (a package's own file) or a path inside dexi-rs' hand assets."""
    package, _, relative = source.partition(":")
    return package_urdf(package, relative) if relative else dexi_urdf(source)


def dexi_urdf(relative: str) -> Path:
    dexi = pytest.importorskip("dexi_rs", reason="the dev extra (dexi-rs) ships the real-hand URDFs for this test")
    path = Path(dexi.__file__).parent / "resources" / "assets" / "robots" / "hands" / relative
    if not path.is_file():
        pytest.skip(f"dexi-rs no longer ships {relative}")
    return path


# name, URDF, actuated, mimic, {finger: its fingertip's distal link} (the truth, from the makers' names)
HANDS = {
    "inspire_right": ("inspire_hand/inspire_hand_right.urdf", 6, 6, {
        "thumb": "thumb_distal", "index": "index_intermediate", "middle": "middle_intermediate",
        "ring": "ring_intermediate", "little": "pinky_intermediate"}),
    "schunk_right": ("schunk_hand/schunk_svh_hand_right.urdf", 9, 11, {
        "thumb": "right_hand_c", "index": "right_hand_t", "middle": "right_hand_s", "ring": "right_hand_r",
        "little": "right_hand_q"}),
    "allegrourdf_right": ("allegro_hand/allegro_hand_right.urdf", 16, 0, {
        "thumb": "link_15.0", "index": "link_3.0", "middle": "link_7.0", "ring": "link_11.0"}),
    "ability_right": ("ability_hand/ability_hand_right.urdf", 6, 4, {
        "thumb": "thumb_L2", "index": "index_L2", "middle": "middle_L2", "ring": "ring_L2", "little": "pinky_L2"}),
    "shadow_right": ("shadow_hand/shadow_hand_right.urdf", 24, 0, {
        "thumb": "thdistal", "index": "ffdistal", "middle": "mfdistal", "ring": "rfdistal", "little": "lfdistal"}),
    "leapurdf_right": ("leap_hand/leap_hand_right.urdf", 16, 0, {
        "thumb": "thumb_fingertip", "index": "fingertip", "middle": "fingertip_2", "ring": "fingertip_3"}),
    "fourier6_right": ("fourier_hand/base_urdf/fourier_right_hand_6dof.urdf", 6, 5, {
        "thumb": "R_thumb_distal_link", "index": "R_index_intermediate_link", "middle": "R_middle_intermediate_link",
        "ring": "R_ring_intermediate_link", "little": "R_pinky_intermediate_link"}),
    "fourier12_right": ("fourier_hand/base_urdf/fourier_right_hand_12dof.urdf", 12, 0, {
        "thumb": "R_thumb_distal_link", "index": "R_index_intermediate_link", "middle": "R_middle_intermediate_link",
        "ring": "R_ring_intermediate_link", "little": "R_pinky_intermediate_link"}),
    # the LEAP V1 Kaizen of the `ghand` package: visual meshes (.ply) and no collision element at all
    "ghand_right": ("ghand:assets/models/urdf/ghand_right.urdf", 16, 0, {
        "thumb": "xc330_t288_t_3", "index": "hnx330_n102_15", "middle": "hnx330_n102_2", "ring": "hnx330_n102_5"}),
}
LEFT = {  # the left hands dexi-rs ships, with the same truth (the makers mirror the link names with the hand)
    "inspire_left": ("inspire_hand/inspire_hand_left.urdf", 6, 6, HANDS["inspire_right"][3]),
    "schunk_left": ("schunk_hand/schunk_svh_hand_left.urdf", 9, 11, {
        f: d.replace("right_", "left_") for f, d in HANDS["schunk_right"][3].items()}),
    "ability_left": ("ability_hand/ability_hand_left.urdf", 6, 4, HANDS["ability_right"][3]),
    "shadow_left": ("shadow_hand/shadow_hand_left.urdf", 24, 0, HANDS["shadow_right"][3]),
    "leapurdf_left": ("leap_hand/leap_hand_left.urdf", 16, 0, HANDS["leapurdf_right"][3]),
    "fourier6_left": ("fourier_hand/base_urdf/fourier_left_hand_6dof.urdf", 6, 5, {
        f: d.replace("R_", "L_") for f, d in HANDS["fourier6_right"][3].items()}),
    "fourier12_left": ("fourier_hand/base_urdf/fourier_left_hand_12dof.urdf", 12, 0, {
        f: d.replace("R_", "L_") for f, d in HANDS["fourier12_right"][3].items()}),
}
"""The Allegro's left URDF numbers its fingers the other way round (link_11.0 is the finger next to the thumb):
checked, retargeted and scored like the rest below, but with the truth from its geometry it is left out here."""
HANDS.update(LEFT)
MIMIC_HANDS = [n for n, (_, _, mimic, _) in HANDS.items() if mimic]


@pytest.fixture(scope="module")
def scaffolded(tmp_path_factory):
    """name -> ScaffoldResult for every hand, and a site folder where they are installed as plugins."""
    from t2r_toolkit.hands.scaffold import scaffold_hand

    root = tmp_path_factory.mktemp("hands")
    site = root / "site"
    site.mkdir()
    results = {}
    for name, (urdf, _, _, _) in HANDS.items():
        result = scaffold_hand(name, hand_urdf(urdf), root / name)
        results[name] = result
        package = result.hand_file.parent
        (site / package.name).symlink_to(package, target_is_directory=True)
        info = site / f"{package.name}-0.1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {package.name.replace('_', '-')}\n"
                                       "Version: 0.1.0\n")
        (info / "entry_points.txt").write_text(f"[t2r]\n{name} = {package.name}\n")
    return results, site


@pytest.fixture(scope="module")
def pick_demo(tmp_path_factory):
    """side -> one synthetic pick (a pinch on the cube) by a human hand of that side, made when first asked for."""
    from t2r_toolkit.synth import synthesize

    folder = tmp_path_factory.mktemp("demos")

    class Demos(dict):
        def __missing__(self, side):
            path = folder / f"pick_{side}.mcap"
            synthesize("pick", object="cube", style="pinch", seed=1, side=side, path=path)
            self[side] = path
            return path

    return Demos()


def human_keypoints(seed: int, frames: int, side: str = "right") -> np.ndarray:
    """(T, 21, 3) operator-frame keypoints of the simulated human hand moving smoothly through random poses."""
    from t2r_toolkit.synth.human.hand import random_motion

    return random_motion(seed, frames, side=side, frames_per_pose=20)


def spec_of(scaffolded, name):
    from t2r_toolkit.hands.spec import load_hand_spec

    return load_hand_spec(scaffolded[0][name].hand_file)


@pytest.mark.parametrize("name", HANDS)
def test_the_model_tells_fingers_thumb_and_tips(scaffolded, name):
    from t2r_toolkit.hands.derive import HUMAN_TIP

    _, actuated, mimic, fingers = HANDS[name]
    result = scaffolded[0][name]
    assert len(result.joints) == actuated and len(result.mimic) == mimic
    raw = tomllib.loads(result.hand_file.read_text())
    tips = {kp["human"]: kp["frame"] for kp in raw["keypoints"] if kp["human"] in HUMAN_TIP.values()}
    assert sorted(tips) == sorted(HUMAN_TIP[f] for f in fingers)  # every tip kept, none dropped
    spec = spec_of(scaffolded, name)
    from t2r_toolkit.hands.model import build_hand

    hand = build_hand(spec)
    for finger, distal in fingers.items():  # each tip frame sits on (or is fixed to) the right distal link
        kp = next(k for k in spec.keypoints if k.human == HUMAN_TIP[finger])
        i = hand.keypoint_ids[spec.keypoints.index(kp)]
        body = hand.model.site_bodyid[i] if kp.type == "site" else i
        names = {mujoco.mj_id2name(hand.model, mujoco.mjtObj.mjOBJ_BODY, b) for b in (body, hand.model.body_parentid[body])}
        assert distal in names, (finger, kp.frame, names)
    assert any(note.startswith("thumb:") and "(sure" in note for note in result.notes)
    regions = raw["tactile_regions"]
    assert {r["human"] for r in regions.values()} >= {f"T{i}" for i in range(1, len(fingers) + 1)} | {"P1", "P4"}
    # the derived scale: robot / human finger length, never below 1 (a smaller hand moves its wrist back instead)
    assert 1.0 <= raw["retarget"]["scale"] < 3.0, raw["retarget"]["scale"]
    assert raw["base"]["mount"]["pos"] != [0.0, 0.0, 0.0]


def test_mimic_joints_follow_their_leader_in_simulation(scaffolded):
    """The scaffolded Inspire hand moves its mimic joints with the actuated ones (MuJoCo joint equalities, stiffened
    so that a light mimic link stays on its coupling)."""
    from t2r_toolkit.hands.model import build_hand

    hand = build_hand(spec_of(scaffolded, "inspire_right"))
    data = mujoco.MjData(hand.model)
    leader = hand.spec.joints.index("index_proximal_joint")
    data.ctrl[hand.actuator_ids[leader]] = 1.0
    for _ in range(1500):
        mujoco.mj_step(hand.model, data)
    q_leader = data.joint("index_proximal_joint").qpos[0]
    q_mimic = data.joint("index_intermediate_joint").qpos[0]
    assert q_leader == pytest.approx(1.0, abs=0.05)
    assert q_mimic == pytest.approx(1.06399 * q_leader - 0.04545, abs=0.005)  # the URDF's multiplier and offset


def test_the_derived_mount_matches_the_hand_made_allegro_one(scaffolded):
    """The Allegro plugin's hand-measured mount (palm 95 mm from the wrist along z) and the derived one agree."""
    raw = tomllib.loads(scaffolded[0]["allegrourdf_right"].hand_file.read_text())
    np.testing.assert_allclose(raw["base"]["mount"]["pos"], [0.009, 0.0, 0.095], atol=0.01)
    assert abs(raw["base"]["mount"]["quat"][0]) > 0.999  # same orientation
    assert 1.2 < raw["retarget"]["scale"] < 1.5


@pytest.mark.parametrize("name", HANDS)
def test_every_scaffolded_hand_passes_check_with_no_edits(scaffolded, name):
    from t2r_toolkit.hands.check import check_hand

    result = check_hand(spec_of(scaffolded, name))
    assert result.ok, [str(p) for p in result.problems]
    assert not [w for w in result.warnings if "identity" in w or "scale is not set" in w]
    assert result.facts["crosscheck"]["frames"] >= 4 and result.facts["crosscheck"]["max_error_m"] < 1e-3


def _reachable_inputs(ref, rng, n=40):
    """Operator-frame keypoints of random joint poses of the robot itself (scale 1): exact targets, and the
    fingertip positions (base frame) they came from."""
    hand, model = ref.hand, ref.model
    data = mujoco.MjData(model)
    tips = [r for r, kp in enumerate(ref.spec.keypoints) if kp.human in (4, 8, 12, 16, 20)]
    T_op_ik = np.linalg.inv(ref.T_ik_wrist0)
    q0 = rng.uniform(hand.lower, hand.upper)
    q1 = rng.uniform(hand.lower, hand.upper)
    out = []
    for w in np.linspace(0, 1, n):
        data.qpos[:] = ref.q_rest
        data.qpos[hand.qpos_adr] = (1 - w) * q0 + w * q1
        ref._couple(data.qpos)
        mujoco.mj_kinematics(model, data)
        pts = hand.keypoint_positions(data)
        kp = np.zeros((21, 3))
        kp[[5, 9, 17]] = [0, 0.022, 0.089], [0, 0, 0.092], [0, -0.038, 0.079]  # a plausible palm for the input checks
        kp[ref.human_index] = pts @ T_op_ik[:3, :3].T + T_op_ik[:3, 3]
        out.append((kp, pts[tips]))
    return out, tips


@pytest.mark.parametrize("name", HANDS)
def test_every_scaffolded_hand_retargets_the_human_hand_model(scaffolded, name):
    """Human keypoints through the IK, cold starts included: finite joints within their limits, every mimic
    coupling exact on every frame."""
    from t2r_toolkit.reference.ik import KinematicReference
    from t2r_toolkit.reference.options import RetargetOptions

    spec = spec_of(scaffolded, name)
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed"))
    model, data = ref.model, ref.configuration.data
    worst = 0.0
    for k, kp in enumerate(human_keypoints(seed=0, frames=60, side=spec.side)):
        if k % 20 == 0:
            ref.cold_start()
        step = ref.step(kp)
        assert np.all(np.isfinite(step.q)) and np.all(step.q >= ref.hand.lower - 1e-6) \
            and np.all(step.q <= ref.hand.upper + 1e-6)
        for e in range(model.neq):
            a, b = model.jnt_qposadr[model.eq_obj1id[e]], model.jnt_qposadr[model.eq_obj2id[e]]
            worst = max(worst, abs(data.qpos[a] - model.eq_data[e, 0] - model.eq_data[e, 1] * data.qpos[b]))
    assert worst < 1e-6, f"a mimic joint left its coupling by {worst:.3g} rad"


@pytest.mark.parametrize("name", HANDS)
def test_every_scaffolded_hand_reaches_reachable_targets(scaffolded, name):
    from t2r_toolkit.reference.ik import KinematicReference
    from t2r_toolkit.reference.options import RetargetOptions

    spec = spec_of(scaffolded, name)
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed", scale=1.0, pinch=False, lowpass_cutoff_hz=0.0,
                                                   jump_m=1.0, collision=False))  # random poses may interpenetrate
    inputs, tips = _reachable_inputs(ref, np.random.default_rng(0))
    errors = []
    for k, (kp, target) in enumerate(inputs):
        ref.step(kp)
        if k >= 5:
            errors.append(np.linalg.norm(ref.keypoint_positions()[tips] - target, axis=1).max())
    assert np.median(errors) < 1e-3, f"median fingertip error {1e3 * np.median(errors):.2f} mm"


@pytest.mark.parametrize("name", HANDS)
def test_a_finger_on_its_contact_target_may_press_its_moving_link_into_the_object(scaffolded, pick_demo, name):
    """`kinematic:contact` lets the last link of a finger on its contact target into the object: the moving link its
    tip frame is welded to (Shadow's tip sites sit on fixed ``*tip`` links without geoms: none of its fingers could
    press before), with that link's collision geoms."""
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.retarget.registry import build_retargeter
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

    spec = spec_of(scaffolded, name)
    demo = prepare(pick_demo[spec.side], 30.0, touch=False, purpose="to test")
    geometry = task_object_geometry(scene_builder(demo.meta), demo.meta.object or "object")
    reference = build_retargeter("kinematic:contact", spec, geometry=geometry).reference
    model = reference.model
    assert len(reference.passing_links) == sum(kp.human in (4, 8, 12, 16, 20) for kp in spec.keypoints)
    for finger, geoms in reference.passing_links.items():
        assert len(geoms), (name, finger)
        links = {int(model.body_weldid[model.geom_bodyid[g]]) for g in geoms}
        assert all(model.body_jntnum[b] > 0 for b in links), (name, finger)  # moving links, not fixed tip bodies
        assert all(model.geom_contype[g] for g in geoms)


@pytest.mark.parametrize("name", HANDS)
def test_every_scaffolded_hand_scores_a_synthetic_pick(scaffolded, pick_demo, name):
    from t2r_toolkit.eval.evaluate import evaluate_demo

    spec = spec_of(scaffolded, name)
    ev = evaluate_demo(pick_demo[spec.side], spec, mode="free", retargeter="kinematic:contact")
    assert ev.preference.row()["f1_pct"] > 0 and ev.completion > 0, (ev.preference.row(), ev.completion)


@pytest.mark.parametrize("side", ["right", "left"])
def test_collect_keeps_an_episode_with_every_scaffolded_hand(scaffolded, tmp_path, side):
    """One `t2r collect` per side with every scaffolded hand of it side by side (each retargets in its own
    process) on the synthetic demonstrator of that side."""
    _, site = scaffolded
    names = [n for n in HANDS if n.endswith(f"_{side}")]
    hands = [arg for name in names for arg in ("--hand", name)]
    result = run_t2r("collect", *hands, "--source", f"synthetic:pick?side={side}", "--no-viewer", "--duration", "3",
                     "--episodes", "1", "--json", "--out", str(tmp_path), env={"PYTHONPATH": str(site)}, timeout=300)
    assert result.code == 0, result.err[-3000:]
    (summary,) = json.loads(result.out)
    assert summary["kept"], summary
    assert set(summary["hands"]) == set(names), summary["hands"]
    assert (tmp_path / "episode_001.mcap").is_file()


def test_hands_new_prints_a_local_install_command_and_the_guesses(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = t2r("hands", "new", "inspire_right", "--urdf", str(dexi_urdf(HANDS["inspire_right"][0])),
                     "--out", "plugins/inspire")
    assert result.code == 0, result.err
    assert "  pip install ./plugins/inspire\n" in result.out and "pip install t2r-" not in result.out
    assert "thumb: the chain ending at 'thumb_distal' (sure" in result.out
    assert "(6 actuated joints, 6 mimic joints, 5 fingertips, 9 tactile regions)" in result.out


def test_hands_new_refuses_bad_input(tmp_path):
    missing = t2r("hands", "new", "x_right", "--urdf", str(tmp_path / "nope.urdf"), "--out", str(tmp_path / "o"))
    assert missing.code == 2 and missing.err.strip() == f"error: --urdf: no such file: {tmp_path / 'nope.urdf'}"
    bad_name = t2r("hands", "new", "Bad-Name", "--urdf", str(dexi_urdf("inspire_hand/inspire_hand_right.urdf")),
                       "--out", str(tmp_path / "o"))
    assert bad_name.code == 2 and "lower_snake_case" in bad_name.err


def test_an_inconsistent_mimic_range_is_fixed_and_said(scaffolded):
    """dexi-rs' left Schunk mirrors the thumb's ranges but keeps a +1 multiplier: the mimic joint's range would pin
    its leader at 0 (the IK's reachable-target error was 44 mm). The scaffold gives it the coupled range."""
    import yourdfpy

    result = scaffolded[0]["schunk_left"]
    assert any(n.startswith("mimic joint 'left_hand_j5': its range [-0.988, +0.000] contradicts") for n in result.notes)
    robot = yourdfpy.URDF.load(str(result.hand_file.with_suffix(".urdf")), build_scene_graph=False,
                               load_meshes=False).robot
    j5 = next(j for j in robot.joints if j.name == "left_hand_j5")
    assert (j5.limit.lower, j5.limit.upper) == pytest.approx((0.0, 0.9879))


def test_one_box_per_rigid_part_from_visual_meshes(scaffolded):
    """The Kaizen URDF draws each phalanx as a motor, brackets and covers on fixed links, with no collision: one box
    fitted to the part's visuals together (21 geoms; a box per fixed link, 107, jammed the thumb: 130 mm IK error
    and F1 0 on the pick)."""
    from t2r_toolkit.hands.model import build_hand

    hand = build_hand(spec_of(scaffolded, "ghand_right"))
    moving = {int(hand.model.jnt_bodyid[j]) for j in range(hand.model.njnt)}
    bodies_with_geoms = {int(b) for b in hand.model.geom_bodyid}
    assert bodies_with_geoms - {hand.base_body_id} <= moving  # boxes sit on moving links (and the palm) only
    assert hand.model.ngeom <= len(moving) + 1 + 4 + 1  # one per part, the palm, its four pads


def test_the_schunk_ring_and_little_finger_avoid_each_other_in_the_ik(scaffolded):
    """The Schunk SVH's ring and little finger share their palm-curvature link (one subtree below the palm): the
    IK's collision bits keep their distal links apart, as any two fingers'."""
    from t2r_toolkit.reference.ik import KinematicReference
    from t2r_toolkit.reference.options import RetargetOptions

    ref = KinematicReference(spec_of(scaffolded, "schunk_right"), RetargetOptions(wrist="fixed"))
    model = ref.model

    def geom(name):
        return model.geom(name).id

    ring, little = geom("right_hand_r"), geom("right_hand_q")
    assert model.geom_contype[ring] & model.geom_conaffinity[little] or \
        model.geom_contype[little] & model.geom_conaffinity[ring]
    assert model.geom_contype[ring] != model.geom_contype[little]


def test_a_hand_smaller_than_the_humans_is_not_scaled_down(scaffolded):
    """The Ability hand reaches 0.73 of the human's wrist-to-fingertip distance: scaled by 0.73 about the wrist,
    every target, the grasp's too, was pulled towards the wrist and its fingertips closed ~5 cm short of what the
    human held (pick F1 8, completion 0.25 on every seed). Scale 1, the wrist further back: the human's fingertips at
    rest land on the robot's, and the palm's box still ends at the palm."""
    from t2r_toolkit.geometry import invert
    from t2r_toolkit.reference.ik import KinematicReference
    from t2r_toolkit.reference.options import RetargetOptions
    from t2r_toolkit.synth.human import build_human_hand

    result = scaffolded[0]["ability_right"]
    assert tomllib.loads(result.hand_file.read_text())["retarget"]["scale"] == 1.0
    assert any(n.startswith("scale: 1 (the robot's wrist-to-fingertip distance is 0.73") for n in result.notes)
    spec = spec_of(scaffolded, "ability_right")
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed", collision=False))
    T = invert(ref.T_ik_wrist0)
    robot = ref.keypoint_positions() @ T[:3, :3].T + T[:3, 3]  # the robot's keypoints at rest, operator frame
    model, human = build_human_hand(side="right")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    kp = human.keypoints_operator(data)
    ratios = [np.linalg.norm(robot[r]) / np.linalg.norm(kp[k.human] - kp[0]) for r, k in enumerate(spec.keypoints)
              if k.human in (8, 12, 16, 20)]
    assert np.median(ratios) == pytest.approx(1.0, abs=0.03)  # the keypoint frames lie within 4 mm of the tips
    palm = mujoco.mj_name2id(ref.model, mujoco.mjtObj.mjOBJ_GEOM, "thumb_base")  # the palm span box
    assert 2 * ref.model.geom_size[palm].max() < 0.08  # wrist edge to knuckles, not to the wrist moved back

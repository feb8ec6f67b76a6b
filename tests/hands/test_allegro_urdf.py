"""The Allegro plugin's URDF (plugins/t2r-allegro) against the public URDF's figures.

The reference table (allegro_hand_right.json) is looked up in ``$T2R_REFERENCE_DIR/hands/``
(default ``<repo>/../shared/reference/hands/``); the tests that need it are skipped when it is
absent. Forward kinematics is recomputed with plain numpy from the reference joint chain and
compared with MuJoCo's own URDF import (``MjSpec.from_file(...).compile()``), which fuses the
fixed ``*_tip`` links into their parents: a tip is the parent body's pose composed with the
fixed tip offset read from the plugin's URDF. Joints are addressed by name only.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from reference_chain import chain, fk
from reference_chain import homogeneous as _homogeneous
from reference_chain import revolute as _revolute
from reference_chain import rpy_to_matrix as _rpy_to_matrix

mujoco = pytest.importorskip("mujoco")

REPO_ROOT = Path(__file__).resolve().parents[2]
PLUGIN_DIR = REPO_ROOT / "plugins" / "t2r-allegro" / "t2r_allegro"
URDF_PATH = PLUGIN_DIR / "allegro_right.urdf"
HAND_FILE = PLUGIN_DIR / "allegro_right.toml"
REFERENCE_DIR = Path(os.environ.get("T2R_REFERENCE_DIR", REPO_ROOT / ".." / "shared" / "reference"))
REFERENCE_JSON = REFERENCE_DIR / "hands" / "allegro_hand_right.json"

TIP_LINKS = ("link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip")
N_SAMPLES = 50
FK_TOL_M = 1e-3
PAD_NAMES = ("palm_pad_1", "palm_pad_2", "palm_pad_3", "palm_pad_4")


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def reference() -> dict:
    if not REFERENCE_JSON.is_file():
        pytest.skip(
            f"Allegro reference table not found at {REFERENCE_JSON}; "
            "set T2R_REFERENCE_DIR to the folder holding hands/allegro_hand_right.json"
        )
    return json.loads(REFERENCE_JSON.read_text())


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjSpec.from_file(str(URDF_PATH)).compile()


@pytest.fixture(scope="module")
def floating_model() -> mujoco.MjModel:
    """The URDF with every link kept as a body (as the toolkit's loader does) and base_link on a free joint.

    With base_link welded to the world, MuJoCo fuses it into the world body (losing its mass) and does
    not filter contacts between it and its child links, as it does once the base moves in a scene.
    """
    spec = mujoco.MjSpec.from_file(str(URDF_PATH))
    spec.compiler.fusestatic = False
    spec = mujoco.MjSpec.from_string(spec.to_xml())
    spec.body("base_link").add_freejoint()
    return spec.compile()


@pytest.fixture(scope="module")
def urdf_joints() -> dict[str, ET.Element]:
    return {j.get("name"): j for j in ET.parse(URDF_PATH).getroot().findall("joint")}


# --------------------------------------------------------------------------- numpy FK


_chain = partial(chain, root="base_link")
_fk = partial(fk, root="base_link")


def _urdf_origin(joint: ET.Element) -> np.ndarray:
    origin = joint.find("origin")
    xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
    return _homogeneous(_rpy_to_matrix(rpy), xyz)


def _set(model, data, q: dict[str, float]) -> None:
    data.qpos[:] = 0.0
    for name, value in q.items():
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_kinematics(model, data)


def _body_pose(data, body: str) -> np.ndarray:
    return _homogeneous(data.body(body).xmat.reshape(3, 3), data.body(body).xpos)


# --------------------------------------------------------------------------- kinematics


def test_tip_fk_matches_reference(reference, model, urdf_joints):
    """Tip frames at random angles: reference chain (numpy) vs MuJoCo parent body + this URDF's tip offset."""
    data = mujoco.MjData(model)
    joints = _revolute(reference)
    rng = np.random.default_rng(20250101)
    worst_pos, worst_rot = 0.0, 0.0
    for _ in range(N_SAMPLES):
        q = {name: float(rng.uniform(j["limit"]["lower"], j["limit"]["upper"])) for name, j in joints.items()}
        _set(model, data, q)
        for tip in TIP_LINKS:
            fixed = urdf_joints[f"joint_{tip.removeprefix('link_')}"]
            sim = _body_pose(data, fixed.find("parent").get("link")) @ _urdf_origin(fixed)
            expected = _fk(reference, tip, q)
            worst_pos = max(worst_pos, float(np.linalg.norm(sim[:3, 3] - expected[:3, 3])))
            worst_rot = max(worst_rot, float(np.abs(sim[:3, :3] - expected[:3, :3]).max()))
    assert worst_pos <= FK_TOL_M, f"tip position error {worst_pos:.3e} m"
    assert worst_rot <= 1e-5, f"tip frame rotation error {worst_rot:.3e}"


def test_link_frames_match_reference(reference, model):
    """Every moving link's body frame at random angles, within 1 mm."""
    data = mujoco.MjData(model)
    joints = _revolute(reference)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = {name: float(rng.uniform(j["limit"]["lower"], j["limit"]["upper"])) for name, j in joints.items()}
        _set(model, data, q)
        for joint in joints.values():
            np.testing.assert_allclose(data.body(joint["child"]).xpos, _fk(reference, joint["child"], q)[:3, 3],
                                       atol=FK_TOL_M, err_msg=joint["child"])


def test_joint_names_ranges_axes_match_reference(reference, model):
    joints = _revolute(reference)
    assert sorted(joints) == sorted(f"joint_{i}.0" for i in range(16))
    hinges = {model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE}
    assert hinges == set(joints), "the URDF's moving joints differ from the reference"
    assert model.njnt == len(joints), "unexpected non-hinge joints"
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    q = {name: float(rng.uniform(j["limit"]["lower"], j["limit"]["upper"])) for name, j in joints.items()}
    _set(model, data, q)
    mujoco.mj_comPos(model, data)  # fills xaxis / xanchor
    for name, ref in joints.items():
        jnt = model.joint(name)
        assert model.jnt_limited[jnt.id], name
        np.testing.assert_allclose(jnt.range, [ref["limit"]["lower"], ref["limit"]["upper"]], atol=1e-9, err_msg=name)
        effort = ref["limit"]["effort"]
        np.testing.assert_allclose(model.jnt_actfrcrange[jnt.id], [-effort, effort], atol=1e-9, err_msg=name)
        # the world-frame axis is independent of how MuJoCo places the body frames
        child = _fk(reference, ref["child"], q)
        axis = child[:3, :3] @ (np.asarray(ref["axis"], float) / np.linalg.norm(ref["axis"]))
        np.testing.assert_allclose(data.xaxis[jnt.id], axis, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(data.xanchor[jnt.id], child[:3, 3], atol=1e-6, err_msg=name)


# --------------------------------------------------------------------------- geometry and mass


def test_collision_boxes_and_masses_match_reference(reference, model, floating_model):
    data = mujoco.MjData(model)
    _set(model, data, {})
    total = 0.0
    for link, info in reference["links"].items():
        total += info["mass"] or 0.0
        pose = _fk(reference, link, {n: 0.0 for n in _revolute(reference)})
        for k, col in enumerate(info["collision"]):
            name = f"{link}_pad" if col["type"] == "mesh" else f"{link}_{k}"
            geom = model.geom(name)
            centre = pose @ np.r_[col["xyz"], 1.0]
            np.testing.assert_allclose(data.geom(name).xpos, centre[:3], atol=1e-6, err_msg=name)
            if col["type"] == "box":
                assert geom.type[0] == mujoco.mjtGeom.mjGEOM_BOX, name
                np.testing.assert_allclose(geom.size, np.asarray(col["size"]) / 2, atol=1e-9, err_msg=name)
            else:  # fingertip mesh -> 12 mm sphere centred where the mesh is
                assert geom.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE, name
                assert geom.size[0] == pytest.approx(0.012, abs=2e-3), name
    assert floating_model.body_subtreemass[0] == pytest.approx(total, rel=1e-9)
    massive = floating_model.body_mass > 0
    assert massive.sum() == sum(1 for info in reference["links"].values() if info["mass"])
    assert np.all(floating_model.body_inertia[massive] > 0)


def test_palm_pads_sit_on_the_palmar_face_in_quadrants(reference, model):
    """Pads: on base_link, proud of the palm boxes' palmar face, in the quadrant their number names."""
    data = mujoco.MjData(model)
    joints = _revolute(reference)
    _set(model, data, {})
    # palmar direction from FK: where the index tip goes when the finger flexes
    flexed = {n: 0.0 for n in joints} | {"joint_1.0": 0.5, "joint_2.0": 0.5}
    palmar = _fk(reference, "link_3.0_tip", flexed)[:3, 3] - _fk(reference, "link_3.0_tip", {})[:3, 3]
    assert np.argmax(np.abs(palmar)) == 0 and palmar[0] > 0, "palm normal is expected along +x of base_link"
    thumb_side = np.sign(_fk(reference, "link_15.0_tip", {})[1, 3])
    palm_boxes = [c for c in reference["links"]["base_link"]["collision"] if c["type"] == "box"]
    face = max(c["xyz"][0] + c["size"][0] / 2 for c in palm_boxes)
    mid_z = np.mean([model.geom(n).pos[2] for n in PAD_NAMES])
    for n in PAD_NAMES:
        geom = model.geom(n)
        assert geom.bodyid[0] == 0, f"{n} must be on base_link (the root)"
        lo, hi = geom.pos - geom.size, geom.pos + geom.size
        assert 0.002 <= 2 * geom.size[0] <= 0.003, n
        assert face - 1e-3 <= lo[0] <= face and hi[0] >= face + 1e-3, f"{n} is not proud of the palm face"
    for n, (finger_side, on_thumb_side) in zip(PAD_NAMES, [(1, 1), (1, 0), (0, 1), (0, 0)]):
        pos = model.geom(n).pos
        assert (pos[2] > mid_z) == bool(finger_side), f"{n} on the wrong (finger/wrist) side"
        assert (np.sign(pos[1]) == thumb_side) == bool(on_thumb_side), f"{n} on the wrong (thumb/little) side"


def test_no_self_contact_when_the_base_floats(reference, floating_model):
    """Zero, mid-range and lower-limit poses are contact-free once base_link moves (as in the scenes).

    (Welded to the world, the palm boxes of the source URDF overlap the finger bases by ~2 mm and
    MuJoCo does not filter world-child contacts.)
    """
    model = floating_model
    data = mujoco.MjData(model)
    joints = _revolute(reference)
    poses = {
        "zero": {n: 0.0 for n in joints},
        "mid": {n: (j["limit"]["lower"] + j["limit"]["upper"]) / 2 for n, j in joints.items()},
        "lower": {n: j["limit"]["lower"] for n, j in joints.items()},
    }
    for label, q in poses.items():
        mujoco.mj_resetData(model, data)
        for name, value in q.items():
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_forward(model, data)
        pairs = [(model.geom(c.geom1).name, model.geom(c.geom2).name) for c in data.contact[: data.ncon]]
        assert data.ncon == 0, f"self-contacts at the {label} pose: {pairs}"


# --------------------------------------------------------------------------- hand file


def test_mount_matches_the_operator_frame(reference):
    """T_wrist_base: palm normal -> x, thumb -> +y, fingers -> +z; wrist at the palm's wrist edge."""
    from t2r_toolkit.hands.spec import load_hand_spec

    spec = load_hand_spec(HAND_FILE)
    T_wrist_base = spec.base.mount.matrix()
    joints = _revolute(reference)
    zero = {n: 0.0 for n in joints}

    def in_wrist(link: str, q: dict[str, float]) -> np.ndarray:
        return (T_wrist_base @ _fk(reference, link, q))[:3, 3]

    flexed = zero | {"joint_5.0": 0.6, "joint_6.0": 0.6}
    palmar = in_wrist("link_7.0_tip", flexed) - in_wrist("link_7.0_tip", zero)
    assert palmar[0] > 0.9 * np.linalg.norm(palmar[:2]), "flexion must move the tip out of the palm (+x)"
    middle_mcp = in_wrist("link_5.0", zero)
    assert abs(middle_mcp[1]) < 1e-6 and middle_mcp[2] > 0.08
    assert np.degrees(np.arctan2(abs(middle_mcp[0]), middle_mcp[2])) < 6.0, "z must point at the middle-finger base"
    assert in_wrist("link_15.0_tip", zero)[1] > 0.05, "the thumb must be on +y"
    assert in_wrist("link_3.0_tip", zero)[1] > 0 > in_wrist("link_11.0_tip", zero)[1]
    # the wrist point is the wrist-side edge of the palm boxes, inside their thickness
    boxes = reference["links"]["base_link"]["collision"]
    wrist_base = np.linalg.inv(T_wrist_base)[:3, 3]
    bottom = min(c["xyz"][2] - c["size"][2] / 2 for c in boxes)
    assert wrist_base[2] == pytest.approx(bottom, abs=1e-3)
    assert all(c["xyz"][0] - c["size"][0] / 2 < wrist_base[0] < c["xyz"][0] + c["size"][0] / 2 for c in boxes)

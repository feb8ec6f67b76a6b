"""LEAP right hand MJCF (t2r_toolkit/hands/leap/leap_right.xml) against the URDF figures.

The reference joint table (leap_hand_right.json, extracted from the public dex-urdf URDF) is
looked up in ``$T2R_REFERENCE_DIR/hands/`` (default ``<repo>/../shared/reference/hands/``); the
tests that need it are skipped when it is absent.  Forward kinematics is recomputed here with
plain numpy from the URDF joint chain and compared with MuJoCo's site positions.  Joints are
always addressed by name, never by the order in which MuJoCo lists them.
"""

from __future__ import annotations

import json
import os
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from reference_chain import chain, fk
from reference_chain import revolute as _revolute

mujoco = pytest.importorskip("mujoco")

REPO_ROOT = Path(__file__).resolve().parents[2]
MODEL_PATH = REPO_ROOT / "t2r_toolkit" / "hands" / "leap" / "leap_right.xml"
REFERENCE_DIR = Path(os.environ.get("T2R_REFERENCE_DIR", REPO_ROOT / ".." / "shared" / "reference"))
REFERENCE_JSON = REFERENCE_DIR / "hands" / "leap_hand_right.json"

TIP_SITES = ("thumb_tip_head", "index_tip_head", "middle_tip_head", "ring_tip_head")
N_SAMPLES = 50
FK_TOL_M = 1e-3


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def reference() -> dict:
    if not REFERENCE_JSON.is_file():
        pytest.skip(
            f"LEAP reference table not found at {REFERENCE_JSON}; "
            "set T2R_REFERENCE_DIR to the folder holding hands/leap_hand_right.json"
        )
    return json.loads(REFERENCE_JSON.read_text())


@pytest.fixture(scope="module")
def model() -> "mujoco.MjModel":
    return mujoco.MjModel.from_xml_path(str(MODEL_PATH))


# --------------------------------------------------------------------------- numpy FK


_chain = partial(chain, root="base")
_fk = partial(fk, root="base")


# --------------------------------------------------------------------------- tests


def test_fingertip_fk_matches_urdf(reference, model):
    data = mujoco.MjData(model)
    joints = _revolute(reference)
    rng = np.random.default_rng(20240611)
    worst_pos = 0.0
    worst_rot = 0.0
    for _ in range(N_SAMPLES):
        q = {
            name: float(rng.uniform(j["limit"]["lower"], j["limit"]["upper"]))
            for name, j in sorted(joints.items(), key=lambda kv: int(kv[0]))
        }
        data.qpos[:] = 0.0
        for name, value in q.items():
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(model, data)
        for site in TIP_SITES:
            expected = _fk(reference, site, q)
            sim_pos = data.site(site).xpos
            sim_rot = data.site(site).xmat.reshape(3, 3)
            worst_pos = max(worst_pos, float(np.linalg.norm(sim_pos - expected[:3, 3])))
            worst_rot = max(worst_rot, float(np.abs(sim_rot - expected[:3, :3]).max()))
    assert worst_pos <= FK_TOL_M, f"fingertip position error {worst_pos:.3e} m"
    assert worst_rot <= 1e-6, f"fingertip frame rotation error {worst_rot:.3e}"


def test_zero_pose_fk_matches_urdf(reference, model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    zero = {name: 0.0 for name in _revolute(reference)}
    for site in TIP_SITES:
        np.testing.assert_allclose(data.site(site).xpos, _fk(reference, site, zero)[:3, 3], atol=1e-9)


def test_joint_names_ranges_axes_match_urdf(reference, model):
    joints = _revolute(reference)
    assert sorted(joints, key=int) == [str(i) for i in range(16)]
    model_names = {model.joint(i).name for i in range(model.njnt)}
    assert model_names == set(joints)
    assert model.nu == 0, "the MJCF must not define actuators"
    assert model.nsensor == 0, "the MJCF must not define sensors"
    for name, ref in joints.items():
        jnt = model.joint(name)
        assert jnt.type[0] == mujoco.mjtJoint.mjJNT_HINGE, name
        assert model.jnt_limited[jnt.id], name
        np.testing.assert_allclose(jnt.range, [ref["limit"]["lower"], ref["limit"]["upper"]], atol=1e-12)
        axis = np.asarray(ref["axis"], dtype=float)
        np.testing.assert_allclose(jnt.axis, axis / np.linalg.norm(axis), atol=1e-12)
        effort = ref["limit"]["effort"]
        np.testing.assert_allclose(model.jnt_actfrcrange[jnt.id], [-effort, effort], atol=1e-12)
        # the hinge sits in the URDF child link, whose parent body is the URDF parent link
        body = model.body(model.jnt_bodyid[jnt.id])
        assert body.name == ref["child"], name
        assert model.body(body.parentid[0]).name == ref["parent"], name


def test_links_masses_and_collision_geoms(reference, model):
    for link, info in reference["links"].items():
        if link.endswith("_tip_head"):
            assert model.site(link).bodyid[0] == model.body(_chain(reference, link)[-1]["parent"]).id
            continue
        body = model.body(link)
        if info["mass"] is not None:
            assert body.mass[0] == pytest.approx(info["mass"], rel=1e-9), link
            assert np.all(body.inertia > 0), link
        for k, col in enumerate(info["collision"]):
            if col["type"] != "box":
                continue
            geom = model.geom(f"{link}_{k}")
            assert geom.bodyid[0] == body.id
            np.testing.assert_allclose(geom.size, np.asarray(col["size"]) / 2, atol=1e-12)
            np.testing.assert_allclose(geom.pos, col["xyz"], atol=1e-12)
    pads = {
        "index_tip_pad": "fingertip",
        "middle_tip_pad": "fingertip_2",
        "ring_tip_pad": "fingertip_3",
        "thumb_tip_pad": "thumb_fingertip",
        "palm_pad_1": "palm_lower",
        "palm_pad_2": "palm_lower",
        "palm_pad_3": "palm_lower",
        "palm_pad_4": "palm_lower",
    }
    for geom_name, body_name in pads.items():
        assert model.body(model.geom(geom_name).bodyid[0]).name == body_name


def test_zero_pose_has_no_self_contact(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pairs = [(model.geom(c.geom1).name, model.geom(c.geom2).name) for c in data.contact[: data.ncon]]
    assert data.ncon == 0, f"self-contacts at qpos=0: {pairs}"


def test_free_motion_is_stable(model):
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))  # private copy: gravity is changed
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    for i in range(model.njnt):
        data.qpos[model.jnt_qposadr[i]] = rng.uniform(*model.jnt_range[i])
    data.qvel[:] = rng.normal(0.0, 2.0, model.nv)
    for _ in range(2000):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert np.abs(data.qvel).max() < 10.0

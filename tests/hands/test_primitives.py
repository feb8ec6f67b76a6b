"""Collision primitives: fitted capsules keep their geom's surface within the stated tolerance, in the built model."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
import trimesh
from conftest import t2r

from t2r_toolkit.errors import ConfigError, T2RError
from t2r_toolkit.hands.model import build_hand
from t2r_toolkit.hands.primitives import box_distance, capsule_surface, fit_box, fit_convex, segment_distance
from t2r_toolkit.hands.spec import find_hand, load_hand_spec, parse_hand_spec, with_collision
from t2r_toolkit.plugins import get_plugins


def _dense_box(half: np.ndarray) -> np.ndarray:
    """Box surface points on a finer grid than the fit's own samples (an independent check)."""
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (20000, 3))
    k = rng.integers(0, 3, len(p))
    p[np.arange(len(p)), k] = np.sign(p[np.arange(len(p)), k])
    corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T
    return np.concatenate([p, corners]) * half


@pytest.mark.parametrize("half", [(0.007, 0.01, 0.002), (0.017, 0.013, 0.011), (0.01, 0.06, 0.015), (0.01,) * 3])
def test_fitted_box_capsule_surface_within_its_deviation(half):
    half = np.array(half)
    fit = fit_box(tuple(half))
    assert np.isclose(np.linalg.norm(fit.axis), 1.0) and np.allclose(fit.pos, 0)
    assert np.abs(fit.axis).max() == 1.0 and half[np.argmax(np.abs(fit.axis))] == half.max()  # the longest side
    box_to_capsule = np.abs(segment_distance(_dense_box(half), fit.axis, fit.half_length) - fit.radius).max()
    capsule_to_box = np.abs(box_distance(capsule_surface(fit.axis, fit.radius, fit.half_length, 31), half)).max()
    assert max(box_to_capsule, capsule_to_box) <= fit.deviation_m + 2e-4
    # no capsule fits a box's corners exactly: at least half the gap between its thinnest side and a cross-section
    # corner (the 2-D bound), and never as bad as the enclosing capsule's
    b, c = np.sort(half)[::-1][1:]
    assert 0.5 * (np.hypot(b, c) - c) - 1e-4 <= fit.deviation_m < np.linalg.norm(half)


def test_a_cube_becomes_a_sphere():
    fit = fit_box((0.01, 0.01, 0.01))
    assert fit.sphere and 0.01 < fit.radius < 0.0174


def test_a_capsule_mesh_fits_itself():
    mesh = trimesh.creation.capsule(height=0.04, radius=0.008, count=[16, 16])  # axis z, 40 mm between centres
    R = trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3]
    fit = fit_convex(mesh.vertices @ R.T + [0.01, -0.02, 0.03])
    assert fit.deviation_m < 5e-4
    assert fit.radius == pytest.approx(0.008, abs=5e-4) and fit.half_length == pytest.approx(0.02, abs=5e-4)
    assert abs(fit.axis @ (R @ [0, 0, 1])) > 0.999
    np.testing.assert_allclose(fit.pos, [0.01, -0.02, 0.03], atol=5e-4)


@pytest.mark.parametrize("name", ["leap_right", "allegro_right"])
def test_built_capsules_stay_within_tolerance_of_the_model_geoms(name):
    """In the compiled hand: each replaced geom's capsule, where the builder put it, against the original box."""
    spec = get_plugins().hands.get(name)
    boxes = build_hand(spec).model
    hand = build_hand(with_collision(spec, "capsules"))
    caps, tolerance = hand.model, spec.collision.tolerance
    replaced = 0
    for g in range(boxes.ngeom):
        if boxes.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX or caps.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            continue
        replaced += 1
        assert caps.geom(g).name == boxes.geom(g).name and caps.geom_bodyid[g] == boxes.geom_bodyid[g]
        R_box, R_cap = (np.zeros(9), np.zeros(9))
        mujoco.mju_quat2Mat(R_box, boxes.geom_quat[g])
        mujoco.mju_quat2Mat(R_cap, caps.geom_quat[g])
        half_length = caps.geom_size[g, 1] if caps.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        surface = capsule_surface(np.array([0, 0, 1.0]), caps.geom_size[g, 0], half_length, 21)
        in_box = (surface @ R_cap.reshape(3, 3).T + caps.geom_pos[g] - boxes.geom_pos[g]) @ R_box.reshape(3, 3)
        assert np.abs(box_distance(in_box, boxes.geom_size[g])).max() <= tolerance + 2e-4, boxes.geom(g).name
    fits = {f.name: f for f in hand.report.collision_fits}
    assert replaced == sum(f.primitive != "box" for f in fits.values()) > 10
    assert all((f.primitive == "box") == (f.deviation_m > tolerance) for f in fits.values())
    # the swap changes no body's mass or inertia
    np.testing.assert_allclose(caps.body_mass, boxes.body_mass)
    np.testing.assert_allclose(caps.body_inertia, boxes.body_inertia)


def test_bad_collision_values_are_one_line_errors():
    with pytest.raises(T2RError, match=r"^--collision 'boxes': expected model or capsules$"):
        find_hand("leap", collision="boxes")
    spec = get_plugins().hands.get("leap")
    raw = spec.model_dump(exclude_none=True)
    for field, value, expected in (("geoms", "spheres", "'model' or 'capsules'"), ("tolerance", 0.0, "greater than 0"),
                                   ("tolerance", 0.2, "less than or equal to 0.05")):
        bad = {**raw, "collision": {**raw["collision"], field: value}}
        with pytest.raises(ConfigError) as err:
            parse_hand_spec(bad, spec.file)
        message = str(err.value)
        assert "\n" not in message and f"collision.{field}" in message and expected in message, message


@pytest.mark.parametrize("command", ["eval", "collect"])
def test_cli_bad_collision_is_one_line_exit_2(command, tmp_path):
    args = [str(tmp_path / "missing.mcap")] if command == "eval" else ["--no-viewer", "--out", str(tmp_path)]
    result = t2r(command, "--collision", "boxes", "--hand", "leap", *args)
    assert (result.code, result.out, result.err) == (2, "", "error: --collision 'boxes': expected model or capsules\n")


def test_a_hand_file_asks_for_capsules_and_a_mesh_becomes_its_capsule(tmp_path):
    """``[collision] geoms = "capsules"`` in a hand file: a URDF finger whose collision is a capsule-shaped mesh
    (STL, lying along the link's y, 10 mm off its origin) is built as that capsule, where the mesh was."""
    from test_check_stages import two_finger_hand

    mesh = trimesh.creation.capsule(height=0.03, radius=0.006, count=[12, 12])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # axis z -> y
    mesh.apply_translation([0.0, 0.0, 0.01])
    mesh.export(tmp_path / "f2.stl")
    path = two_finger_hand(tmp_path)
    urdf = (tmp_path / "two.urdf").read_text().replace(
        '<link name="f2"/>', '<link name="f2"><collision><geometry><mesh filename="f2.stl"/></geometry></collision></link>')
    (tmp_path / "two.urdf").write_text(urdf)
    (tmp_path / "two.toml").write_text(path.read_text() + '[collision]\ngeoms = "capsules"\ntolerance = 0.002\n')
    spec = load_hand_spec(path)
    meshes, capsules = build_hand(with_collision(spec, "model")).model, build_hand(spec).model
    g = [i for i in range(meshes.ngeom) if meshes.geom_type[i] == mujoco.mjtGeom.mjGEOM_MESH]
    assert len(g) == 1
    g = g[0]
    assert capsules.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
    assert capsules.geom_size[g, :2] == pytest.approx([0.006, 0.015], abs=5e-4)
    data = mujoco.MjData(capsules)
    mujoco.mj_kinematics(capsules, data)
    np.testing.assert_allclose(data.geom_xpos[g] - data.xpos[capsules.geom_bodyid[g]], [0, 0, 0.01], atol=5e-4)
    axis = data.geom_xmat[g].reshape(3, 3)[:, 2]  # a capsule's axis is its z
    assert abs(axis @ data.xmat[capsules.geom_bodyid[g]].reshape(3, 3)[:, 1]) > 0.999


def test_hands_check_lists_the_fits():
    result = t2r("hands", "check", "leap", "--collision", "capsules")
    assert result.code == 0, result.err
    line = result.out.splitlines()[-1]
    assert line.startswith("collision: 62 of 71 geoms as capsules or spheres (surface within 5.0 mm), 9 beyond 5 mm "
                           "kept: palm_lower_3, "), line
    assert t2r("hands", "check", "leap").out.splitlines()[-1].startswith("leap_right: ok")  # none with the model's


def test_eval_and_collect_run_on_capsules(tmp_path):
    """``--collision capsules`` reaches the retargeter and the reconstruction: eval records it, collect runs on it."""
    from test_collect import scripted_pick

    pick = scripted_pick(tmp_path / "pick.mcap", seconds=1.0)
    result = t2r("eval", str(pick), "--collision", "capsules", "--out", str(tmp_path / "eval"), "--json")
    assert result.code == 0, result.err
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert (metrics["collision"], metrics["rows"][0]["frames"]) == ("capsules", 30)
    result = t2r("collect", "--no-viewer", "--collision", "capsules", "--source", f"replay:{pick}", "--out",
                 str(tmp_path / "demos"), "--json")
    assert result.code == 0, result.err
    (summary,) = json.loads(result.out)
    assert summary["kept"]


def test_a_retargeting_process_builds_its_hand_on_capsules(tmp_path):
    """The live loop's per-hand process (`RemoteRetargeter`) gets ``--collision`` too: its targets are those of a
    local retargeter on capsules, not on the model's boxes (the IK settles elsewhere with other geoms)."""
    from test_collect import scripted_pick

    from t2r_toolkit.demo.reader import read_demo
    from t2r_toolkit.retarget.contract import Observation
    from t2r_toolkit.retarget.kinematic import KinematicRetargeter
    from t2r_toolkit.retarget.remote import RemoteRetargeter
    from t2r_toolkit.types import HandMotionFrame

    demo = read_demo(scripted_pick(tmp_path / "pick.mcap", seconds=1.0))
    kp, wrist = demo["/human/keypoints"], demo["/human/wrist"]
    frames = [HandMotionFrame(t_device=float(kp.t[i]), t_host=float(kp.t[i]), keypoints=kp.data[i],
                              wrist=wrist.data[i], side="right") for i in range(0, 30, 6)]
    boxes, capsules = KinematicRetargeter(find_hand("leap")), KinematicRetargeter(find_hand("leap", collision="capsules"))
    remote = RemoteRetargeter("kinematic", "leap", collision="capsules")
    try:
        remote.wait_ready(60.0)
        apart = 0.0
        for f in frames:
            obs = Observation(f.t, f)
            q = remote.push(obs).q
            np.testing.assert_array_equal(q, capsules.push(obs).q)
            apart = max(apart, np.abs(q - boxes.push(obs).q).max())
        assert apart > 0.1
    finally:
        remote.close()

"""The hand file: structural validation with field paths, and name resolution against the model."""

from __future__ import annotations

import shutil
import tomllib

import numpy as np
import pytest
import tomli_w

from conftest import LEAP_TOML, run_t2r
from t2r_toolkit.errors import ConfigError, ConfigErrors
from t2r_toolkit.hands.check import check_hand
from t2r_toolkit.hands.spec import Pose, load_hand_spec, rpy_to_wxyz, wxyz_to_matrix


def leap_variant(tmp_path, edit) -> str:
    """A copy of the LEAP hand folder with ``edit(raw_dict)`` applied to its hand file."""
    raw = tomllib.loads(LEAP_TOML.read_text())
    shutil.copyfile(LEAP_TOML.parent / raw["model"], tmp_path / raw["model"])
    edit(raw)
    path = tmp_path / "leap_right.toml"
    path.write_text(tomli_w.dumps(raw))
    return str(path)


def test_leap_file_loads():
    spec = load_hand_spec(LEAP_TOML)
    assert spec.name == "leap_right" and spec.aliases == ["leap"] and spec.dof == 16
    assert [r.human for r in spec.tactile_regions.values()] == ["T1", "T2", "T3", "T4", "P1", "P2", "P3", "P4"]
    assert spec.model_path.is_file()


def test_unknown_key_names_the_field_and_the_valid_keys(tmp_path):
    path = leap_variant(tmp_path, lambda raw: raw["tactile_regions"]["index_tip"].update(geom=["x"]))
    with pytest.raises(ConfigError) as err:
        load_hand_spec(path)
    assert str(err.value) == ("leap_right.toml: tactile_regions.index_tip.geom: unknown key; "
                              "expected one of: geoms, human, sensor, description")


def test_missing_field(tmp_path):
    path = leap_variant(tmp_path, lambda raw: raw["base"].pop("body"))
    with pytest.raises(ConfigError, match=r"^leap_right.toml: base.body: required field is missing$"):
        load_hand_spec(path)


def test_several_structural_errors_are_all_reported(tmp_path):
    def edit(raw):
        raw["side"] = "middle"
        raw["keypoints"][0]["human"] = 21
    with pytest.raises(ConfigErrors) as err:
        load_hand_spec(leap_variant(tmp_path, edit))
    fields = [e.field for e in err.value.errors]
    assert fields == ["side", "keypoints[0].human"]


@pytest.mark.parametrize("edit, field, fragment", [
    (lambda raw: raw["joints"].__setitem__(3, "dip_flex"), "joints[3]", "no joint 'dip_flex' in the model"),
    (lambda raw: raw["tactile_regions"]["index_tip"].update(geoms=["index_tip_pads"]),
     "tactile_regions.index_tip.geoms[0]", "no geom 'index_tip_pads' in the model; did you mean 'index_tip_pad'? "
                                           "geoms on body 'fingertip':"),
    (lambda raw: raw["keypoints"][1].update(frame="index_tip"), "keypoints[1].frame", "no site 'index_tip' in the model"),
    (lambda raw: raw["base"].update(body="palm"), "base.body", "no body 'palm' in the model"),
])
def test_wrong_names_fail_with_the_field_path(tmp_path, edit, field, fragment):
    spec = load_hand_spec(leap_variant(tmp_path, edit))
    result = check_hand(spec)
    assert not result.ok
    messages = [str(p) for p in result.problems]
    assert any(m.startswith(f"leap_right.toml: {field}: {fragment}") for m in messages), messages


def test_wrong_joint_lists_valid_names(tmp_path):
    spec = load_hand_spec(leap_variant(tmp_path, lambda raw: raw["joints"].__setitem__(0, "00")))
    (problem,) = [p for p in check_hand(spec).problems if p.field == "joints[0]"]
    assert "valid: 0," in problem.message  # the closest name first
    # the joint dropped from the list is reported as unlisted
    assert any(p.field == "joints" and "'0'" not in p.message and "0" in p.message for p in check_hand(spec).problems)


def test_hands_check_cli_prints_one_line_per_problem_and_exits_2(tmp_path):
    def edit(raw):
        raw["joints"][3] = "dip_flex"
        raw["tactile_regions"]["index_tip"]["geoms"] = ["if_tip_pad"]
    result = run_t2r("hands", "check", leap_variant(tmp_path, edit))
    assert result.code == 2
    lines = [line for line in result.err.splitlines() if line.startswith("leap_right.toml:")]
    assert len(lines) == 3, result.err  # wrong joint, wrong geom, joint '3' no longer listed
    assert lines[0].startswith("leap_right.toml: joints[3]: no joint 'dip_flex' in the model; valid:")
    assert lines[1].startswith("leap_right.toml: tactile_regions.index_tip.geoms[0]: no geom 'if_tip_pad'")
    assert "Traceback" not in result.err


def test_hands_check_cli_structural_error_exit_2(tmp_path):
    result = run_t2r("hands", "check", leap_variant(tmp_path, lambda raw: raw.update(colour="red")))
    assert result.code == 2
    assert result.err.strip().startswith("leap_right.toml: colour: unknown key; expected one of: name, aliases")
    assert "Traceback" not in result.err


def test_hands_check_ok():
    result = run_t2r("hands", "check", "leap")
    assert result.code == 0, result.err
    assert result.out.strip() == ("leap_right: ok (16 DoF, 8 tactile regions, 18 bodies, 75 geoms; "
                                  "FK = Pinocchio's within 0.000 mm at 8 frames)")


def test_pose_rotation_forms_agree():
    rpy = [0.3, -0.7, 1.2]
    pose_rpy = Pose(pos=[0.1, 0, 0], rpy=rpy)
    pose_quat = Pose(pos=[0.1, 0, 0], quat=list(rpy_to_wxyz(rpy)))
    np.testing.assert_allclose(pose_rpy.matrix(), pose_quat.matrix(), atol=1e-12)
    cx, sx, cy, sy, cz, sz = np.cos(0.3), np.sin(0.3), np.cos(-0.7), np.sin(-0.7), np.cos(1.2), np.sin(1.2)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    np.testing.assert_allclose(wxyz_to_matrix(rpy_to_wxyz(rpy)), Rz @ Ry @ Rx, atol=1e-12)
    with pytest.raises(ValueError, match="either quat or rpy"):
        Pose(quat=[1, 0, 0, 0], rpy=[0, 0, 0])
    with pytest.raises(ValueError, match="unit quaternion"):
        Pose(quat=[2, 0, 0, 0])

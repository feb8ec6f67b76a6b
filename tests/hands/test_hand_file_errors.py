"""Bad hand files are one-line config errors naming the file and field, never tracebacks or crashes.

Each case writes a real hand folder (a copy of the LEAP hand file and its MJCF) and damages one thing.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import LEAP_TOML, run_t2r, t2r
from t2r_toolkit.errors import ConfigError, T2RError
from t2r_toolkit.hands.check import check_hand
from t2r_toolkit.hands.model import build_hand
from t2r_toolkit.hands.spec import load_hand_spec

LEAP_DIR = LEAP_TOML.parent


def leap_copy(folder: Path, replace: tuple[str, str] | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(LEAP_DIR / "leap_right.xml", folder / "leap_right.xml")
    text = LEAP_TOML.read_text()
    if replace is not None:
        assert replace[0] in text, replace[0]
        text = text.replace(*replace, 1)
    (folder / "leap_right.toml").write_text(text)
    return folder / "leap_right.toml"


NUMBERS = [  # (what the TOML gets, the field named in the error, words of the message)
    (("scale = 1.25", "scale = inf"), "retarget.scale", "finite"),
    (("scale = 1.25", "scale = 50.0"), "retarget.scale", "less than or equal to 10"),
    (("mount = { pos = [-0.019193,", "mount = { pos = [nan,"), "base.mount.pos[0]", "finite"),
    (("mount = { pos = [-0.019193,", "mount = { pos = [3.0,"), "base.mount.pos[0]", "less than or equal to 1"),
    (("kp = 3.0 ", "kp = inf "), "actuators.kp", "finite"),
    (("weight = 0.2", "weight = nan"), "keypoints[4].weight", "finite"),
]


@pytest.mark.parametrize("replace, field, words", NUMBERS)
def test_every_number_is_finite_and_in_range(tmp_path, replace, field, words):
    with pytest.raises(ConfigError) as err:
        load_hand_spec(leap_copy(tmp_path, replace))
    assert err.value.file == "leap_right.toml" and err.value.field == field
    assert words in err.value.message


def test_infinite_scale_is_one_line_exit_2_not_a_crash(tmp_path):
    """`scale = inf` crashed MuJoCo (SIGSEGV) in `t2r retarget`; `--scale inf` did too."""
    bad = leap_copy(tmp_path / "hand", NUMBERS[0][0])
    checked = t2r("hands", "check", str(bad), only_builtins=True)
    assert checked.code == 2
    assert checked.err.strip().splitlines() == ["leap_right.toml: retarget.scale: Input should be a finite number"]
    keypoints = tmp_path / "kp.npy"
    np.save(keypoints, np.zeros((2, 21, 3)))
    # a real process: the failure this guards against was a segmentation fault
    retarget = run_t2r("retarget", "--hand", "leap", "--keypoints", str(keypoints), "--scale", "inf",
                       "--out", str(tmp_path / "q.npy"), only_builtins=True)
    assert retarget.code == 2, retarget.err
    assert retarget.err.strip() == "error: retarget option scale must be a finite number, got inf"


def test_retarget_options_refuse_non_finite_numbers():
    from t2r_toolkit.reference.options import OptionsError, RetargetOptions

    for bad in ({"scale": float("inf")}, {"scale": float("nan")}, {"jump_m": float("inf")}, {"damping": float("nan")},
                {"scale": 11.0}):
        with pytest.raises(OptionsError):
            RetargetOptions(**bad)
    RetargetOptions(wrist_cost=float("inf"))  # documented: the wrist exactly on the human's


@pytest.mark.parametrize("content, words", [
    (b"\x00\x9f\x92\x96 binary \xff\xfe", "not a text (UTF-8) hand file"),
    (b"x = " + b"[" * 5000 + b"]" * 5000, "nested too deeply"),
    (b"name = 'x\n", "not valid TOML"),
])
def test_unreadable_toml_is_a_config_error(tmp_path, content, words):
    path = tmp_path / "hand.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        load_hand_spec(path)
    assert err.value.file == "hand.toml" and words in err.value.message
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("model, content, words", [
    ("leap_right.xml", b"<mujoco><worldbody><body name='a'></worldbody>", "leap_right.xml: not well-formed XML"),
    ("leap_right.xml", bytes(range(256)) * 4, "leap_right.xml: not a text (UTF-8) MJCF file"),
    ("hand.urdf", b"<robot name='x'><link name='a'></robot>", "not well-formed XML"),
    ("hand.urdf", bytes(range(256)) * 4, "not a text (UTF-8) URDF file"),
    ("hand.urdf", b"<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/>"
                  b"<child link='b'/></joint></robot>", "child link 'b' is not a link"),
])
def test_broken_or_binary_model_is_a_config_error(tmp_path, model, content, words):
    hand = leap_copy(tmp_path, ('model = "leap_right.xml"', f'model = "{model}"'))
    (tmp_path / model).write_bytes(content)
    spec = load_hand_spec(hand)
    result = check_hand(spec)
    assert not result.ok
    (problem,) = result.problems
    assert words in str(problem) and "\n" not in str(problem), str(problem)
    with pytest.raises(T2RError):
        build_hand(spec)


def test_model_outside_the_hand_folder_needs_allow_outside(tmp_path):
    hand = leap_copy(tmp_path / "plugin", ('model = "leap_right.xml"', 'model = "../../.."'))
    with pytest.raises(ConfigError) as err:
        load_hand_spec(hand)
    assert err.value.field == "model" and "outside the hand's folder" in err.value.message
    assert "--allow-outside" in err.value.message
    # a model in a sibling folder loads when the user allows it
    shutil.copyfile(LEAP_DIR / "leap_right.xml", tmp_path / "leap_right.xml")
    hand.write_text(hand.read_text().replace('model = "../../.."', 'model = "../leap_right.xml"'))
    with pytest.raises(ConfigError):
        load_hand_spec(hand)
    assert build_hand(load_hand_spec(hand, allow_outside=True)).dof == 16
    cli = t2r("hands", "check", str(hand), only_builtins=True)
    assert cli.code == 2 and "--allow-outside" in cli.err
    assert t2r("hands", "check", "--allow-outside", str(hand), only_builtins=True).code == 0


def test_mjcf_include_of_an_absolute_path_needs_allow_outside(tmp_path):
    outside = tmp_path / "elsewhere" / "extra.xml"
    outside.parent.mkdir()
    outside.write_text("<mujoco><worldbody><body name='outside_box' pos='1 0 0'><geom size='0.01'/></body>"
                       "</worldbody></mujoco>")
    hand = leap_copy(tmp_path / "plugin")
    xml = hand.parent / "leap_right.xml"
    xml.write_text(xml.read_text().replace("</mujoco>", f'<include file="{outside}"/>\n</mujoco>'))
    with pytest.raises(ConfigError) as err:
        build_hand(load_hand_spec(hand))
    assert err.value.field == "model" and "<include> file" in err.value.message and str(outside) in err.value.message
    model = build_hand(load_hand_spec(hand, allow_outside=True)).model
    assert model.body("outside_box").id > 0


def test_urdf_mesh_outside_the_hand_folder_needs_allow_outside(tmp_path):
    import trimesh

    mesh = tmp_path / "elsewhere" / "box.stl"
    mesh.parent.mkdir()
    trimesh.creation.box([0.02, 0.02, 0.02]).export(mesh)
    folder = tmp_path / "plugin"
    folder.mkdir()
    (folder / "hand.urdf").write_text(f"""<robot name="h"><link name="palm"><collision><geometry>
        <mesh filename="{mesh}"/></geometry></collision></link><link name="f"/>
        <joint name="j" type="revolute"><parent link="palm"/><child link="f"/><axis xyz="0 0 1"/>
        <limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>""")
    (folder / "hand.toml").write_text('name = "h"\nside = "right"\nmodel = "hand.urdf"\njoints = ["j"]\n'
                                      '[base]\nbody = "palm"\n[actuators]\nkp = 1.0\n')
    with pytest.raises(ConfigError) as err:
        build_hand(load_hand_spec(folder / "hand.toml"))
    assert "mesh" in err.value.message and "outside the hand's folder" in err.value.message
    assert build_hand(load_hand_spec(folder / "hand.toml", allow_outside=True)).model.ngeom == 1

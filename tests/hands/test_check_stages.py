"""`t2r hands check` fails (exit 2, naming what and where) for a hand that some stage cannot use, and warns about
an identity mount or an unset scale. Each case is a real hand folder: LEAP's MJCF or a small URDF written here."""

from __future__ import annotations

import shutil

from conftest import LEAP_TOML, t2r
from t2r_toolkit.hands.check import check_hand
from t2r_toolkit.hands.spec import load_hand_spec

URDF = """<robot name="two"><link name="palm">{palm}</link>
  <link name="f1"><collision><origin xyz="0 0 0.02"/><geometry><box size="0.01 0.01 0.04"/></geometry></collision></link>
  <link name="f1_tip"/>
  <joint name="j1" type="revolute"><parent link="palm"/><child link="f1"/><origin xyz="0 0.02 0.05"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="t1" type="fixed"><parent link="f1"/><child link="f1_tip"/><origin xyz="0 0 {tip}"/></joint>
  <link name="f2"/>
  <joint name="j2" type="revolute"><parent link="palm"/><child link="f2"/><origin xyz="0 -0.02 0.05"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
  <link name="f2_tip"/>
  <joint name="t2" type="fixed"><parent link="f2"/><child link="f2_tip"/><origin xyz="0 0 0.04"/></joint>
</robot>"""
PALM = '<collision><origin xyz="0 0 0.025"/><geometry><box size="0.02 0.06 0.05"/></geometry></collision>'
TOML = """name = "two"
side = "right"
model = "two.urdf"
joints = ["j1", "j2"]
[base]
body = "palm"
mount = {{ pos = [0.0, 0.0, 0.05], rpy = [0.0, 0.0, 0.3] }}
[actuators]
kp = 1.0
[retarget]
scale = 1.2
[[keypoints]]
human = 8
frame = "f1_tip"
[[keypoints]]
human = 12
frame = "f2_tip"
{regions}
"""
REGIONS = '[tactile_regions.index_tip]\ngeoms = ["f1"]\nhuman = "T2"\n'


def two_finger_hand(tmp_path, *, palm=PALM, tip=0.04, regions=REGIONS, mount=None):
    (tmp_path / "two.urdf").write_text(URDF.format(palm=palm, tip=tip))
    text = TOML.format(regions=regions)
    if mount is not None:
        text = text.replace("mount = { pos = [0.0, 0.0, 0.05], rpy = [0.0, 0.0, 0.3] }", mount)
    (tmp_path / "two.toml").write_text(text)
    return tmp_path / "two.toml"


def problems(path) -> list[str]:
    return [str(p) for p in check_hand(load_hand_spec(path)).problems]


def test_a_finger_with_no_collision_geometry_fails(tmp_path):
    (problem,) = problems(two_finger_hand(tmp_path))
    assert problem == ("two.toml: keypoints[1].frame: the finger of 'f2_tip' (from body 'f2') has no collision geometry: "
                       "it can neither touch the object nor be kept from the other fingers")


def test_no_tactile_region_fails(tmp_path):
    found = problems(two_finger_hand(tmp_path, regions=""))
    assert any(p.startswith("two.toml: tactile_regions: the hand declares no tactile region") for p in found)


def test_a_base_with_no_palm_geometry_fails(tmp_path):
    found = problems(two_finger_hand(tmp_path, palm=""))
    assert any(p.startswith("two.toml: base.body: 'palm' and the bodies fixed to it carry no collision geometry")
               for p in found)


def test_a_tip_on_its_joint_fails(tmp_path):
    """The old scaffolder's mistake: the fingertip keypoint on the distal link's origin, i.e. on its joint."""
    found = problems(two_finger_hand(tmp_path, tip=0.0))
    assert any(p.startswith("two.toml: keypoints[0].frame: 'f1_tip' lies on the axis of joint 'j1'") for p in found)


def test_a_region_geom_that_never_collides_fails(tmp_path):
    folder = tmp_path / "leap"
    folder.mkdir()
    shutil.copyfile(LEAP_TOML.parent / "leap_right.xml", folder / "leap_right.xml")
    xml = (folder / "leap_right.xml").read_text()
    (folder / "leap_right.xml").write_text(xml.replace('name="palm_pad_1"', 'name="palm_pad_1" contype="0" '
                                                       'conaffinity="0"', 1))
    shutil.copyfile(LEAP_TOML, folder / "leap_right.toml")
    result = t2r("hands", "check", str(folder / "leap_right.toml"), only_builtins=True)
    assert result.code == 2
    assert result.err.strip().splitlines()[-1] == (
        "leap_right.toml: tactile_regions.palm_1.geoms[0]: geom 'palm_pad_1' takes part in no collision "
        "(contype = conaffinity = 0): the region can never feel anything")


def test_identity_mount_and_unset_scale_warn_but_pass(tmp_path):
    (tmp_path / "two.urdf").write_text(URDF.format(palm=PALM, tip=0.04).replace(
        '<link name="f2"/>', '<link name="f2"><collision><origin xyz="0 0 0.02"/><geometry><box size="0.01 0.01 '
                             '0.04"/></geometry></collision></link>'))
    text = TOML.format(regions=REGIONS).replace("mount = { pos = [0.0, 0.0, 0.05], rpy = [0.0, 0.0, 0.3] }\n", "")
    (tmp_path / "two.toml").write_text(text.replace("scale = 1.2\n", ""))
    result = t2r("hands", "check", str(tmp_path / "two.toml"), only_builtins=True)
    assert result.code == 0, result.err
    assert "warning: base.mount is the identity" in result.err
    assert "warning: retarget.scale is not set (1.0)" in result.err
    assert result.out.startswith("two: ok (2 DoF, 1 tactile regions")


def test_a_hand_without_regions_reads_empty_region_forces(tmp_path):
    """eval and collect crashed in `region_forces` (`need at least one array to stack`) on such a hand."""
    import mujoco
    import numpy as np

    from t2r_toolkit.hands.model import build_hand

    hand = build_hand(load_hand_spec(two_finger_hand(tmp_path, regions="")))
    data = mujoco.MjData(hand.model)
    assert hand.region_forces(data).shape == (0,)
    assert hand.region_forces(np.zeros((5, hand.model.nsensordata))).shape == (5, 0)

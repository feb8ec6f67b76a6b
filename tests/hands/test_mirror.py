"""The left hand of a mirrored pair scaffolded from its URDF, given the mirror image of the right hand's input,
does what the right hand does, mirrored: a derivation that treats the two sides differently shows here, apart
from the demonstrations (a left and a right pick of the same seed are different grasps).

The dexi-rs Inspire pair is an exact mirror (joint origins, axes and ranges); the human left hand is the right one
with y flipped in the operator frame (`t2r_toolkit.synth.human.model.mirror_pos`), so the left hand's keypoints on
the mirrored input must be the right hand's with y flipped."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from t2r_toolkit.hands.scaffold import scaffold_hand
from t2r_toolkit.hands.spec import load_hand_spec
from t2r_toolkit.reference.ik import KinematicReference
from t2r_toolkit.reference.options import RetargetOptions
from t2r_toolkit.reference.surface import support_point
from t2r_toolkit.synth.human.hand import random_motion

MIRROR = np.diag([1.0, -1.0, 1.0])
"""The operator frame's sagittal mirror: a right hand's operator-frame points -> its mirror image, a left hand."""


def test_a_box_end_supports_at_its_middle():
    """Along a box's axis the whole end face is furthest; a rounding-level tilt must not pick one of its corners
    (the mirrored tilt picks the other: 8 mm apart on an Inspire fingertip box)."""
    model = mujoco.MjSpec.from_string('<mujoco><worldbody><geom type="box" size="0.008 0.006 0.02"/></worldbody>'
                                      '</mujoco>').compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for tilt in (1e-12, -1e-12, 1e-5):
        p = support_point(model, data, 0, np.array([tilt, -tilt, 1.0]) / np.sqrt(1 + 2 * tilt**2))
        np.testing.assert_allclose(p, [0, 0, 0.02], atol=1e-9)
    tilted = np.array([0.5, 0.0, 1.0]) / np.sqrt(1.25)  # a real tilt: its corner edge is furthest
    np.testing.assert_allclose(support_point(model, data, 0, tilted), [0.008, 0, 0.02], atol=1e-9)


@pytest.fixture(scope="module")
def inspire_pair(tmp_path_factory):
    from test_scaffold import dexi_urdf

    out = tmp_path_factory.mktemp("mirror")
    return {side: load_hand_spec(scaffold_hand(f"inspire_{side}", dexi_urdf(f"inspire_hand/inspire_hand_{side}.urdf"),
                                               out / side).hand_file) for side in ("right", "left")}


def operator_keypoints(spec, keypoints: np.ndarray, **options) -> np.ndarray:
    """(T, n, 3) [m] the hand's keypoint frames (fingertips on their surface points) in the operator frame."""
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed", lowpass_cutoff_hz=0.0, tip_offset="surface",
                                                   **options))
    T = np.linalg.inv(ref.T_ik_wrist0)
    out = []
    for kp in keypoints:
        ref.step(kp)
        out.append(ref.keypoint_positions() @ T[:3, :3].T + T[:3, 3])
    return np.array(out)


def test_left_hand_on_the_mirrored_motion_is_the_right_hand_mirrored(inspire_pair):
    assert [k.human for k in inspire_pair["right"].keypoints] == [k.human for k in inspire_pair["left"].keypoints]
    keypoints = random_motion(0, 40, side="right")
    np.testing.assert_allclose(random_motion(0, 40, side="left"), keypoints @ MIRROR, atol=1e-12)
    a = operator_keypoints(inspire_pair["right"], keypoints)
    b = operator_keypoints(inspire_pair["left"], keypoints @ MIRROR)
    gap_mm = 1e3 * np.linalg.norm(b @ MIRROR - a, axis=-1)
    assert gap_mm[0].max() < 0.5, gap_mm[0]  # the rest pose: the fingertips' surface points
    assert np.median(gap_mm) < 0.5, np.median(gap_mm)

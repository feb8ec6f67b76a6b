"""`t2r hands check` compares the compiled MuJoCo hand with Pinocchio's own reading of the model file."""

from __future__ import annotations

import mujoco
import pytest

from conftest import LEAP_TOML
from t2r_toolkit.hands.check import check_hand
from t2r_toolkit.hands.crosscheck import FK_TOLERANCE_M, pinocchio_crosscheck
from t2r_toolkit.hands.model import build_hand
from t2r_toolkit.hands.spec import load_hand_spec
from t2r_toolkit.plugins import get_plugins


def test_leap_mjcf_agrees_with_pinocchio_at_every_keypoint():
    hand = build_hand(load_hand_spec(LEAP_TOML))
    cross = pinocchio_crosscheck(hand)
    assert not cross.skipped and not cross.unmatched
    assert cross.checked == [kp.frame for kp in hand.spec.keypoints]
    assert max(cross.max_error_m.values()) < 1e-6
    facts = check_hand(hand.spec).facts["crosscheck"]
    assert facts["frames"] == 8 and facts["max_error_m"] < 1e-6


@pytest.mark.parametrize("name", get_plugins().hands.names())
def test_every_registered_hand_agrees_with_pinocchio(name):
    hand = build_hand(get_plugins().hands.get(name))
    cross = pinocchio_crosscheck(hand)
    assert not cross.skipped and cross.checked
    assert max(cross.max_error_m.values()) < FK_TOLERANCE_M


def _mimic_hand(tmp_path):
    from t2r_toolkit.hands.scaffold import scaffold_hand
    from test_scaffold import dexi_urdf

    result = scaffold_hand("inspire_right", dexi_urdf("inspire_hand/inspire_hand_right.urdf"), tmp_path / "pkg")
    return build_hand(load_hand_spec(result.hand_file))


def test_a_wrong_mimic_coupling_is_caught(tmp_path):
    """An import that inverted a mimic multiplier (MuJoCo equality) moves a fingertip by centimetres."""
    hand = _mimic_hand(tmp_path)
    good = pinocchio_crosscheck(hand)
    assert max(good.max_error_m.values()) < 1e-6 and len(good.checked) >= 5
    eq = next(e for e in range(hand.model.neq) if hand.model.joint(hand.model.eq_obj1id[e]).name
              == "index_intermediate_joint")
    hand.model.eq_data[eq, 1] *= -1
    bad = pinocchio_crosscheck(hand)
    frame, error = bad.worst
    assert frame == "index_tip" and error > 5 * FK_TOLERANCE_M
    assert all(bad.max_error_m[f] < 1e-6 for f in bad.checked if not f.startswith("index"))


def test_a_shifted_body_is_caught(tmp_path):
    """A body put 2 mm off its URDF origin (a fused or re-parented link) fails the 1 mm tolerance."""
    hand = _mimic_hand(tmp_path)
    body = mujoco.mj_name2id(hand.model, mujoco.mjtObj.mjOBJ_BODY, "thumb_distal")
    hand.model.body_pos[body, 0] += 0.002
    cross = pinocchio_crosscheck(hand)
    assert cross.max_error_m["thumb_tip"] == pytest.approx(0.002, abs=2e-4)
    assert cross.max_error_m["index_tip"] < 1e-6

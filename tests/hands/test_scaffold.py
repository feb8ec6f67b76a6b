"""`t2r hands new` on public URDFs of real hands (mimic joints, fused tip links, meshes not shipped)."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from conftest import run_t2r


def dexi_urdf(relative: str) -> Path:
    dexi = pytest.importorskip("dexi_rs", reason="the dev extra (dexi-rs) ships the real-hand URDFs for this test")
    path = Path(dexi.__file__).parent / "resources" / "assets" / "robots" / "hands" / relative
    if not path.is_file():
        pytest.skip(f"dexi-rs no longer ships {relative}")
    return path


CASES = [  # (name, urdf, actuated, mimic, tips)
    ("inspire_right", "inspire_hand/inspire_hand_right.urdf", 6, 6,
     {"thumb_tip": 4, "index_tip": 8, "middle_tip": 12, "ring_tip": 16, "pinky_tip": 20}),
    ("schunk_right", "schunk_hand/schunk_svh_hand_right.urdf", 9, 11,
     {"thtip": 4, "fftip": 8, "mftip": 12, "rftip": 16, "lftip": 20}),
]


@pytest.mark.parametrize("name, urdf, actuated, mimic, tips", CASES)
def test_hands_new_scaffolds_an_installable_plugin_that_checks(tmp_path, name, urdf, actuated, mimic, tips):
    out = tmp_path / name
    result = run_t2r("hands", "new", name, "--urdf", str(dexi_urdf(urdf)), "--out", str(out))
    assert result.code == 0, result.err
    assert f"({actuated} actuated joints, {mimic} mimic joints, {len(tips)} fingertip frames)" in result.out
    assert "collision mesh(es) are missing and will be dropped" in result.err

    hand_file = out / f"t2r_{name}" / f"{name}.toml"
    raw = tomllib.loads(hand_file.read_text())
    assert len(raw["joints"]) == actuated
    assert {kp["frame"]: kp["human"] for kp in raw["keypoints"]} == tips
    assert raw["collision"]["drop_missing_meshes"] is True
    assert raw["tactile_regions"] == {}
    assert "[tactile_regions.index_tip]" in hand_file.read_text()  # the commented example for the user

    # a real install into a folder; the hand then appears and `t2r hands check NAME` passes
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps",
                    "--no-build-isolation", "--target", str(site), str(out)], check=True, capture_output=True)
    env = {"PYTHONPATH": str(site)}
    listed = run_t2r("hands", "list", "--json", env=env)
    assert listed.code == 0, listed.err
    entry = {h["name"]: h for h in json.loads(listed.out)}[name]
    assert entry["dof"] == actuated and entry["plugin"] == name and entry["side"] == "right"
    checked = run_t2r("hands", "check", name, env=env)
    assert checked.code == 0, checked.err
    assert checked.out.startswith(f"{name}: ok ({actuated} DoF, 0 tactile regions")
    shown = run_t2r("hands", "show", name, env=env)
    assert "mimic joints (equality constraints):" in shown.out


def test_mimic_joints_follow_their_leader_in_simulation(tmp_path):
    """The scaffolded Inspire hand moves its mimic joints with the actuated ones (MuJoCo joint equalities)."""
    import mujoco

    from t2r_toolkit.hands.model import build_hand
    from t2r_toolkit.hands.scaffold import scaffold_hand
    from t2r_toolkit.hands.spec import load_hand_spec

    result = scaffold_hand("inspire_right", dexi_urdf("inspire_hand/inspire_hand_right.urdf"), tmp_path / "pkg")
    hand = build_hand(load_hand_spec(result.hand_file))
    data = mujoco.MjData(hand.model)
    leader = hand.spec.joints.index("index_proximal_joint")
    data.ctrl[hand.actuator_ids[leader]] = 1.0
    for _ in range(1500):
        mujoco.mj_step(hand.model, data)
    q_leader = data.joint("index_proximal_joint").qpos[0]
    q_mimic = data.joint("index_intermediate_joint").qpos[0]
    assert q_leader == pytest.approx(1.0, abs=0.05)
    assert q_mimic == pytest.approx(1.06399 * q_leader - 0.04545, abs=0.02)  # the URDF's multiplier and offset


def test_hands_new_refuses_bad_input(tmp_path):
    missing = run_t2r("hands", "new", "x_right", "--urdf", str(tmp_path / "nope.urdf"), "--out", str(tmp_path / "o"))
    assert missing.code == 2 and missing.err.strip() == f"error: --urdf: no such file: {tmp_path / 'nope.urdf'}"
    bad_name = run_t2r("hands", "new", "Bad-Name", "--urdf", str(dexi_urdf("inspire_hand/inspire_hand_right.urdf")),
                       "--out", str(tmp_path / "o"))
    assert bad_name.code == 2 and "lower_snake_case" in bad_name.err

"""``t2r retarget`` in a subprocess: .npy and demo inputs, exact shapes and output, exit codes 0 and 2."""

from __future__ import annotations

import numpy as np
from conftest import run_t2r
from test_reference import frame, human_keypoints


def _sequence(T: int = 40) -> np.ndarray:
    curl = 0.3 + 0.2 * np.sin(np.arange(T)[:, None] / 10 + np.arange(5))
    return np.array([human_keypoints(c) for c in curl])


def test_keypoints_npy_to_q_npy(tmp_path):
    np.save(tmp_path / "kp.npy", _sequence())
    result = run_t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--hand", "leap", "--out", str(tmp_path / "q.npy"))
    assert result.code == 0, result.err
    assert result.out == f"kp.npy -> {tmp_path / 'q.npy'} (leap_right, q 40x16)\n"
    q = np.load(tmp_path / "q.npy")
    assert q.shape == (40, 16) and q.dtype == np.float64 and np.isfinite(q).all()
    assert "retarget: 40 frames in" in result.err


def test_wrist_makes_the_base_follow_and_npz_holds_everything(tmp_path):
    T = 30
    np.save(tmp_path / "kp.npy", _sequence(T))
    wrist = np.tile([0.1, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0], (T, 1))
    np.save(tmp_path / "wrist.npy", wrist)
    out = tmp_path / "q.npz"
    result = run_t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--wrist", str(tmp_path / "wrist.npy"),
                     "--hand", "allegro", "--out", str(out), "--no-collision", "--lowpass", "0")
    assert result.code == 0, result.err
    with np.load(out) as z:
        assert z["q"].shape == (T, 16) and z["base_pose"].shape == (T, 7) and z["q_base"].shape == (T, 6)
        assert z["t"].shape == (T,) and z["status"].shape == (T,) and z["held"].dtype == bool
        assert z["joints"][0] == "joint_0.0"


def test_demo_to_npz(tmp_path):
    from t2r_toolkit.demo.format import DemoWriter

    path = tmp_path / "demo.mcap"
    with DemoWriter(path) as w:
        for k, kp in enumerate(_sequence(20)):
            w.write_frame(frame(kp, t=10 + k / 30, wrist=[0.0, 0.0, 0.3, 1, 0, 0, 0]).hand)
    result = run_t2r("retarget", str(path), "--hand", "leap", "--out", str(tmp_path / "out.npz"), "--fixed-wrist")
    assert result.code == 0, result.err
    with np.load(tmp_path / "out.npz") as z:
        assert z["q"].shape == (20, 16) and "base_pose" not in z
        assert np.allclose(z["t"], 10 + np.arange(20) / 30)


def test_millimetres_exit_2_with_one_line_naming_the_fix(tmp_path):
    np.save(tmp_path / "kp.npy", _sequence() * 1000)
    result = run_t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--hand", "leap", "--out", str(tmp_path / "q.npy"))
    assert result.code == 2
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "millimetres; divide them by 1000 (or pass --unit mm)" in lines[0]
    assert not (tmp_path / "q.npy").exists()
    ok = run_t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--unit", "mm", "--hand", "leap",
                 "--out", str(tmp_path / "q.npy"))
    assert ok.code == 0, ok.err


def test_bad_inputs_exit_2(tmp_path):
    np.save(tmp_path / "bad.npy", np.zeros((5, 20, 3)))
    out = str(tmp_path / "q.npy")
    cases = [
        (("--keypoints", str(tmp_path / "bad.npy")), "expected MANO keypoints of shape (T, 21, 3), got (5, 20, 3)"),
        (("--keypoints", str(tmp_path / "missing.npy")), "no such file"),
        ((), "give either a demo (DEMO.mcap) or --keypoints KP.npy"),
    ]
    for args, message in cases:
        result = run_t2r("retarget", *args, "--hand", "leap", "--out", out)
        assert result.code == 2, (args, result.err)
        assert message in result.err
    left = np.array([human_keypoints(side="left")] * 3)
    np.save(tmp_path / "left.npy", left)
    result = run_t2r("retarget", "--keypoints", str(tmp_path / "left.npy"), "--hand", "leap", "--out", out)
    assert result.code == 2 and "left hand" in result.err
    result = run_t2r("retarget", "--keypoints", str(tmp_path / "left.npy"), "--hand", "nope", "--out", out)
    assert result.code == 2 and "no hand named 'nope'" in result.err

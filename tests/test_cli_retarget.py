"""``t2r retarget`` (the CLI run in-process): .npy and demo inputs, exact shapes and output, exit codes 0 and 2, the
input mistakes refused in one line before any work."""

from __future__ import annotations

import numpy as np
from conftest import t2r
from test_reference import frame, human_keypoints


def _sequence(T: int = 40) -> np.ndarray:
    curl = 0.3 + 0.2 * np.sin(np.arange(T)[:, None] / 10 + np.arange(5))
    return np.array([human_keypoints(c) for c in curl])


def test_keypoints_npy_to_q_npy(tmp_path):
    np.save(tmp_path / "kp.npy", _sequence())
    result = t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--hand", "leap", "--out", str(tmp_path / "q.npy"))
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
    result = t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--wrist", str(tmp_path / "wrist.npy"),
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
    result = t2r("retarget", str(path), "--hand", "leap", "--out", str(tmp_path / "out.npz"), "--fixed-wrist")
    assert result.code == 0, result.err
    with np.load(tmp_path / "out.npz") as z:
        assert z["q"].shape == (20, 16) and "base_pose" not in z
        assert np.allclose(z["t"], 10 + np.arange(20) / 30)


def test_millimetres_exit_2_with_one_line_naming_the_fix(tmp_path):
    np.save(tmp_path / "kp.npy", _sequence() * 1000)
    result = t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--hand", "leap", "--out", str(tmp_path / "q.npy"))
    assert result.code == 2
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "millimetres; divide them by 1000 (or pass --unit mm)" in lines[0]
    assert not (tmp_path / "q.npy").exists()
    ok = t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--unit", "mm", "--hand", "leap",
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
        result = t2r("retarget", *args, "--hand", "leap", "--out", out)
        assert result.code == 2, (args, result.err)
        assert message in result.err
    left = np.array([human_keypoints(side="left")] * 3)
    np.save(tmp_path / "left.npy", left)
    result = t2r("retarget", "--keypoints", str(tmp_path / "left.npy"), "--hand", "leap", "--out", out)
    assert result.code == 2 and "left hand" in result.err
    result = t2r("retarget", "--keypoints", str(tmp_path / "left.npy"), "--hand", "nope", "--out", out)
    assert result.code == 2 and "no hand named 'nope'" in result.err


def test_keypoint_files_of_the_wrong_kind_are_one_line_errors_naming_the_file(tmp_path):
    """An .npz archive, strings, complex numbers: refused in one line (they were a TypeError traceback, or for
    complex values silently retargeted on their real part)."""
    out = str(tmp_path / "q.npy")
    good = _sequence(5)
    np.savez(tmp_path / "kp.npz", keypoints=good)
    (tmp_path / "archive.npy").write_bytes((tmp_path / "kp.npz").read_bytes())  # an .npz saved under .npy
    np.save(tmp_path / "strings.npy", good.astype(str))
    np.save(tmp_path / "complex.npy", good + 0j)
    np.save(tmp_path / "wrist_c.npy", np.tile([0, 0, 0.3, 1, 0, 0, 0], (5, 1)) + 1j)
    np.save(tmp_path / "kp.npy", good)
    cases = [
        (("--keypoints", str(tmp_path / "kp.npz")), (f"{tmp_path / 'kp.npz'}: an .npz archive (arrays: keypoints); "
                                                     "keypoints must be one .npy array")),
        (("--keypoints", str(tmp_path / "archive.npy")), "an .npz archive (arrays: keypoints)"),
        (("--keypoints", str(tmp_path / "strings.npy")), (f"{tmp_path / 'strings.npy'} (keypoints): expected real "
                                                          "numbers (float or integer coordinates), got strings")),
        (("--keypoints", str(tmp_path / "complex.npy")), ("(keypoints): expected real numbers (float or integer "
                                                          "coordinates), got complex numbers (dtype complex128)")),
        (("--keypoints", str(tmp_path / "kp.npy"), "--wrist", str(tmp_path / "wrist_c.npy")),
         "wrist_c.npy (wrist poses): expected real numbers (float or integer coordinates), got complex numbers"),
    ]
    for args, message in cases:
        result = t2r("retarget", *args, "--hand", "leap", "--out", out)
        assert result.code == 2, (args, result.err)
        assert result.err.count("\n") == 1 and result.err.startswith("error: ") and message in result.err, result.err
    assert not (tmp_path / "q.npy").exists()


def test_an_out_that_cannot_be_written_is_refused_before_any_work(tmp_path):
    np.save(tmp_path / "kp.npy", _sequence(5))
    missing = tmp_path / "no" / "such" / "q.npy"
    result = t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--hand", "leap", "--out", str(missing))
    assert result.code == 2
    assert result.err == f"error: --out {missing}: the folder {missing.parent} does not exist (create it first)\n"
    assert "retarget:" not in result.err  # nothing was retargeted
    folder = tmp_path / "q.npy"
    folder.mkdir()
    result = t2r("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--hand", "leap", "--out", str(folder))
    assert result.code == 2 and "is a folder; give a file name ending in .npy or .npz" in result.err


def test_long_inputs_show_a_rich_progress_bar_on_a_terminal(tmp_path):
    """rich draws the bar when stderr is a terminal (TTY_COMPATIBLE=1 tells it so here); in a pipe one plain line
    per finished run, and nothing below 300 frames."""
    np.save(tmp_path / "kp.npy", _sequence(320))
    args = ("retarget", "--keypoints", str(tmp_path / "kp.npy"), "--hand", "leap", "--out", str(tmp_path / "q.npy"),
            "--no-collision")
    tty = t2r(*args, env={"TTY_COMPATIBLE": "1"})
    assert tty.code == 0, tty.err
    assert "retarget kp.npy" in tty.err and "320/320" in tty.err and "━" in tty.err and "\x1b[" in tty.err
    pipe = t2r(*args, env={"TTY_COMPATIBLE": "0"})
    assert pipe.code == 0, pipe.err
    assert "retarget kp.npy: 320/320 frames (100%)\n" in pipe.err and "\x1b[" not in pipe.err
    np.save(tmp_path / "kp.npy", _sequence(40))
    short = t2r(*args, env={"TTY_COMPATIBLE": "0"})
    assert short.code == 0 and "frames (" not in short.err


def test_a_registered_retargeter_on_a_demo_matches_the_offline_runner(tmp_path):
    """``--retargeter NAME`` runs the registry's retargeter as `t2r eval` does (here the object-aware one, which needs
    the task's object); the kinematic reference's IK options do not go with it."""
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry
    from t2r_toolkit.synth import synthesize

    demo = tmp_path / "pick.mcap"
    synthesize("pick", object="cube", style="pinch", seed=2, path=demo)
    result = t2r("retarget", str(demo), "--hand", "leap", "--retargeter", "kinematic:contact",
                 "--out", str(tmp_path / "q.npz"))
    assert result.code == 0, result.err
    assert result.out.strip().startswith("pick.mcap -> ") and "(leap_right, kinematic:contact, q " in result.out
    prepared = prepare(demo, 30.0, touch=False)
    geometry = task_object_geometry(scene_builder(prepared.meta), prepared.meta.object)
    spec = get_plugins().hands.get("leap")
    expected = run_retargeter(build_retargeter("kinematic:contact", spec, geometry=geometry), prepared)
    with np.load(tmp_path / "q.npz") as z:
        np.testing.assert_array_equal(z["q"], expected.q)
    bad = t2r("retarget", str(demo), "--hand", "leap", "--retargeter", "kinematic:contact", "--scale", "1.3",
              "--out", str(tmp_path / "q2.npz"))
    assert bad.code == 2 and bad.err.count("\n") == 1 and "for the kinematic reference alone" in bad.err

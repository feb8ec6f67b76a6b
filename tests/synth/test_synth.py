"""The synthetic demonstrator: every task completes, the file looks like a real recording, styles touch
differently, the help it gets is reported, the ``synthetic:`` driver streams in real time, the CLI works."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest

from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.errors import ConfigError, T2RError, UnknownNameError
from t2r_toolkit.sensors.base import open_driver
from t2r_toolkit.sensors.touch import human_touch
from t2r_toolkit.sim.scene import new_scene
from t2r_toolkit.synth import SynthConfig, SynthesisError, load_synth_config, synthesize
from t2r_toolkit.synth.human import operator_frame_from_keypoints
from t2r_toolkit.synth.runner import ASSIST_TOPIC
from t2r_toolkit.tasks import get_task
from t2r_toolkit.types import HandMotionFrame, ObjectPoseFrame, TaxelFrame
from tests.conftest import t2r

EPOCH = 1_700_000_000.0
SEED = 2
# one demonstration per task (the fastest reliable object and style of each), plus a power grasp to compare
CASES = {
    "pick": ("pick", "cylinder", "pinch"),
    "drawer": ("drawer", "bar", "pinch"),
    "rotate": ("rotate", "cube", "pinch"),
    "wipe": ("wipe", "eraser", "tripod"),
    "pick-power": ("pick", "cylinder", "power"),
}
META_KEYS = {"task", "object", "seed", "randomize", "layout", "hand_side", "style", "speed", "person", "assistance",
             "completion", "synthetic", "rates_hz", "synth_config"}


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """Each case synthesized once for the whole module: (SynthResult, Demo)."""
    folder = tmp_path_factory.mktemp("synth")
    out = {}

    def get(case):
        if case not in out:
            task, obj, style = CASES[case]
            r = synthesize(task, object=obj, style=style, seed=SEED, path=folder / f"{case}.mcap", host_epoch=EPOCH)
            out[case] = (r, read_demo(r.path))
        return out[case]

    return get


@pytest.mark.parametrize("case", ["pick", "drawer", "rotate", "wipe"])
def test_every_task_completes_with_streams_at_the_device_rates(demos, case):
    result, demo = demos(case)
    task, obj, style = CASES[case]
    assert result.kept and result.completion >= 0.9 and result.failure is None
    meta = demo.metadata
    assert META_KEYS <= set(meta)
    assert (meta["task"], meta["object"], meta["style"], meta["seed"], meta["randomize"]) == (task, obj, style, SEED, True)
    assert meta["synthetic"] is True and meta["layout"] == "juqiao_right" and meta["hand_side"] == "right"
    assert meta["completion"] == pytest.approx(result.completion) and meta["completion"] >= 0.9
    assert 90 - 5 <= demo.rate("/human/wrist") <= 90 + 5
    assert 90 - 5 <= demo.rate("/human/keypoints") <= 90 + 5
    assert 100 - 5 <= demo.rate("/human/taxels") <= 100 + 5
    assert 30 - 3 <= demo.rate("/object/pose") <= 30 + 3
    assert demo["/human/taxels"].data.dtype == np.uint8 and demo["/human/taxels"].data.shape[1:] == (256,)
    assert demo["/human/keypoints"].data.shape[1:] == (21, 3)
    touch = human_touch(demo)
    assert touch.contact.shape == (len(demo["/human/taxels"]), 9)
    assert touch.source.startswith("calibrated")  # the rest at the start is an unloaded stretch
    assert touch.contact[:, :2].any(axis=0).all()  # every style here uses the thumb and the index pads


def test_the_metadata_rebuilds_the_demonstrated_scene(demos):
    """`t2r eval` rebuilds the scene from task/object/seed/randomize: the object starts where it was tracked."""
    _, demo = demos("pick")
    meta = demo.metadata
    scene = new_scene()
    inst = get_task(meta["task"]).build(scene, object=meta["object"], seed=meta["seed"], randomize=meta["randomize"])
    first = demo["/object/pose"].data[:10, :3].mean(axis=0)
    assert np.linalg.norm(first - np.asarray(inst.object.pose_world[:3])) < 0.008  # tracker noise and offset


def test_hand_motion_is_in_the_operator_frame_with_small_noise(demos):
    _, demo = demos("pick")
    kp, wrist = demo["/human/keypoints"].data, demo["/human/wrist"].data
    np.testing.assert_allclose(kp[:, 0], 0.0, atol=1e-12)  # keypoint 0 is the wrist, the frame's origin
    np.testing.assert_allclose(np.linalg.norm(wrist[:, 3:], axis=1), 1.0, atol=1e-9)
    # the frame rebuilt from the noisy keypoints is the identity within the noise (a few degrees)
    R = np.array([operator_frame_from_keypoints(k, "right")[:3, :3] for k in kp[::20]])
    angle = np.degrees(np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert angle.max() < 6.0
    # keypoint noise is there but small: frame-to-frame jitter of a fingertip while the hand rests
    rest = kp[:80, 8]
    assert 0.0005 < np.std(np.diff(rest, axis=0)) < 0.004
    assert 0.06 < np.linalg.norm(kp[0, 12]) < 0.22  # a human hand's length


def test_each_stream_has_its_own_clock(demos):
    _, demo = demos("pick")
    hand, glove, pose = demo["/human/wrist"], demo["/human/taxels"], demo["/object/pose"]
    assert np.isnan(hand.t_device).all() and np.isnan(glove.t_device).all()  # neither device sends a clock
    assert np.isfinite(pose.t_device).all() and (np.diff(pose.t_device) > 0).all()  # the camera stamps frames
    for s in (hand, glove, pose):
        assert (np.diff(s.t_host) > 0).all()
        assert s.t_host[0] >= EPOCH
    dt = np.diff(glove.t_host)
    assert 1e-5 < dt.std() < 0.003  # receive jitter, but no gaps
    assert np.all(pose.t_host - (pose.t_device - pose.t_device[0] + pose.t_host[0]) > -0.02)  # delivered late
    starts = sorted([hand.t_host[0], glove.t_host[0], pose.t_host[0]])
    assert starts[-1] - starts[0] > 0.0  # the devices start out of phase


def test_styles_leave_different_touch(tmp_path):
    """A pinch touches with the thumb and index pads only; a power grasp with every finger and the palm (the style's
    own pattern: the human touch model, which adds the person's ways and the glove's flaws, is off)."""
    fractions = {}
    off = SynthConfig.model_validate({"touch": {"enabled": False}})
    for case in ("pick", "pick-power"):
        task, obj, style = CASES[case]
        demo = read_demo(synthesize(task, object=obj, style=style, seed=SEED, config=off, path=tmp_path / f"{case}.mcap",
                                    host_epoch=EPOCH).path)
        touch = human_touch(demo)
        fractions[case] = dict(zip(touch.layout.region_names, touch.contact.mean(axis=0)))
    pinch, power = fractions["pick"], fractions["pick-power"]
    palm = ("P1", "P2", "P3", "P4")
    assert all(pinch[p] < 0.01 for p in palm)
    assert sum(power[p] > 0.1 for p in palm) >= 2
    assert pinch["T1"] > 0.2 and pinch["T2"] > 0.2
    assert all(pinch[t] < 0.05 for t in ("T3", "T4", "T5"))
    assert all(power[t] > 0.1 for t in ("T3", "T4", "T5"))


def test_assistance_is_bounded_logged_and_summarised(demos):
    for case in ("pick", "wipe"):
        result, demo = demos(case)
        a = demo.metadata["assistance"]
        cfg = SynthConfig().assist
        assert a["bound_force_n"] == cfg.max_force_n and a["bound_torque_nm"] == cfg.max_torque_nm
        w = demo[ASSIST_TOPIC].data
        f, tau = np.linalg.norm(w[:, :3], axis=1), np.linalg.norm(w[:, 3:], axis=1)
        assert f.max() <= cfg.max_force_n + 1e-9 and tau.max() <= cfg.max_torque_nm + 1e-9
        assert a["max_force_n"] == pytest.approx(f.max(), abs=1e-4)
        assert a["fraction_assisted"] == pytest.approx(np.mean((f > 0) | (tau > 0)), abs=1e-3)
        if result.attempts == 1 and case == "pick":  # pick needs no help on a first attempt
            assert a["fraction_assisted"] == 0.0


def test_a_demonstration_that_never_completes_is_retried_then_refused(tmp_path, caplog):
    cfg = SynthConfig(max_attempts=2, max_duration_s=2.0)  # cut before the grasp: never completes
    with pytest.raises(SynthesisError, match=r"reached at most 0 % in 2 attempts .*ran past max_duration_s"):
        synthesize("pick", object="cube", seed=0, config=cfg, path=tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()
    assert "retrying with a new attempt seed" in caplog.text
    r = synthesize("pick", object="cube", seed=0, config=cfg, path=tmp_path / "x.mcap", raise_on_failure=False)
    assert not r.kept and r.attempts == 2 and r.completion == 0.0 and r.path is None


def test_bad_names_and_config_fail_clearly(tmp_path):
    with pytest.raises(UnknownNameError, match="no task named 'pik'; registered: drawer, pick, rotate, wipe"):
        synthesize("pik")
    with pytest.raises(UnknownNameError, match="registered: bottle, cube, cylinder, large_cube, mug, sphere"):
        synthesize("pick", object="mugg")
    with pytest.raises(UnknownNameError, match="grasp style for task 'wipe' named 'power'; registered: pinch, tripod"):
        synthesize("wipe", style="power")
    with pytest.raises(T2RError, match="too short"):
        synthesize("pick", object="cube", style="power")
    with pytest.raises(UnknownNameError, match="no speed named 'brisk'"):
        synthesize("pick", speed="brisk")
    bad = tmp_path / "synth.toml"
    bad.write_text("[object_pose]\nrate_hz = 15\nrate = 3\n")
    with pytest.raises(ConfigError, match=r"synth.toml: object_pose.rate: unknown key; expected one of: rate_hz"):
        load_synth_config(bad)
    bad.write_text("[object_pose]\nrate_hz = 15\n")
    assert load_synth_config(bad).object_pose.rate_hz == 15 and load_synth_config(bad).glove.rate_hz == 100


def test_synthetic_driver_streams_the_three_kinds_in_real_time():
    with open_driver("synthetic:pick?object=cube&seed=2") as driver:
        assert driver.kind == "demo" and driver.uri == "synthetic:pick"
        t0 = time.monotonic()
        frames = []
        while time.monotonic() - t0 < 1.2:
            frame = driver.read(timeout=0.5)
            if frame is not None:
                frames.append((time.monotonic(), frame))
        recorded = driver._times[: len(frames)]
    kinds = {type(f) for _, f in frames}
    assert kinds == {HandMotionFrame, TaxelFrame, ObjectPoseFrame}
    assert all(b >= a for a, b in itertools.pairwise(recorded))  # time order across the streams
    host = [f.t_host for _, f in frames]
    assert all(b >= a for a, b in itertools.pairwise(host))  # restamped on delivery
    span_data, span_wall = recorded[-1] - recorded[0], frames[-1][0] - frames[0][0]
    assert span_data == pytest.approx(span_wall, rel=0.15, abs=0.05)  # paced in real time
    assert 150 < len(frames) / span_wall < 300  # ~90 + 100 + 30 frames per second


def test_cli_writes_a_demonstration_and_refuses_an_unknown_task(tmp_path):
    r = t2r("demo", "synth", "--task", "pick", "--seed", "1", "--count", "1", "--out", str(tmp_path))
    assert r.code == 0, r.err
    path = tmp_path / "pick_cube_pinch_1.mcap"
    assert r.out.startswith(f"{path}: completion ") and "assistance" in r.out and "duration" in r.out
    assert "attempt 1" in r.err  # progress on stderr
    demo = read_demo(path)
    assert demo.metadata["task"] == "pick" and demo.metadata["completion"] >= 0.9
    bad = t2r("demo", "synth", "--task", "pik", "--out", str(tmp_path))
    assert bad.code == 2
    assert bad.err.strip() == "error: no task named 'pik'; registered: drawer, pick, rotate, wipe; did you mean 'pick'?"


def test_left_hand_demonstration_uses_the_left_glove(tmp_path):
    r = synthesize("pick", object="cube", seed=2, side="left", path=tmp_path / "left.mcap", host_epoch=EPOCH)
    demo = read_demo(r.path)
    assert demo.metadata["layout"] == "juqiao_left" and demo.metadata["hand_side"] == "left"
    assert demo["/human/taxels"].meta["sensor_type"] == "1" and demo["/human/wrist"].meta["side"] == "left"
    touch = human_touch(demo)
    assert touch.contact[:, 0].any() and touch.contact[:, 1].any()
    kp = demo["/human/keypoints"].data[0]
    assert kp[[1, 2, 3, 4], 1].mean() < kp[[17, 18, 19, 20], 1].mean()  # y towards the little finger


def test_same_seed_same_demonstration(demos, tmp_path):
    result, demo = demos("pick")
    task, obj, style = CASES["pick"]
    again = synthesize(task, object=obj, style=style, seed=SEED, path=tmp_path / "again.mcap", host_epoch=EPOCH)
    other = read_demo(again.path)
    np.testing.assert_array_equal(other["/human/taxels"].data, demo["/human/taxels"].data)
    np.testing.assert_array_equal(other["/object/pose"].t_host, demo["/object/pose"].t_host)
    assert math.isclose(again.completion, result.completion)

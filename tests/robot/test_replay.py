"""Replaying a synthetic demonstration on the emulated LEAP bus: tracking, the recording on the demonstration's
clock, tactile fidelity from it, and the CLI (its output, SIGTERM -> torque off, a bus fault -> one line)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import run_t2r, t2r

from t2r_toolkit.demo.format import DemoWriter
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.robot.controller import HandController
from t2r_toolkit.robot.recording import DemoClock, ReplayRecording, TactileReaders, replay_path, with_replay
from t2r_toolkit.robot.replay import plan_replay, play, tracking_error
from t2r_toolkit.sensors.lines import FsrEmulator, TwinTacEmulator


@pytest.fixture(scope="module")
def demo_path(tmp_path_factory):
    from t2r_toolkit.synth import synthesize

    path = tmp_path_factory.mktemp("replay") / "pick_cube_pinch_1.mcap"
    synthesize("pick", object="cube", style="pinch", seed=1, path=path)
    return path


def test_a_replay_tracks_the_plan_and_records_on_the_demo_clock(demo_path, leap, bus, robot, tmp_path):
    raw = read_demo(demo_path)
    plan = plan_replay(raw, leap, start_s=2.5, duration_s=2.0)
    assert plan.duration == pytest.approx(2.0, abs=0.05) and plan.q.shape == (len(plan.t), 16)
    clock = DemoClock(float(plan.t[0]), speed=1.0)
    out = tmp_path / "pick.replay.mcap"
    with TwinTacEmulator(rate=100.0) as twintac, FsrEmulator(rate=100.0) as fsr, \
            DemoWriter(out, metadata={**raw.metadata, "replay": {"of": demo_path.name}}) as writer:
        recording = ReplayRecording(writer, clock, f"dynamixel:{bus.address}")
        readers = TactileReaders([f"twintac:{twintac}", f"fsr:{fsr}"], recording.on_tactile)
        try:
            with HandController.for_robot(robot, on_cycle=recording.on_cycle) as hand:
                result = play(plan, hand, clock=clock)
        finally:
            readers.close()
    tracking = tracking_error(plan, recording.cycles)
    print(f"tracking error over {tracking.cycles} cycles: median {math.degrees(tracking.median):.2f} deg, "
          f"p95 {math.degrees(tracking.p95):.2f} deg, max {math.degrees(tracking.max):.2f} deg")
    assert result.completed and tracking.cycles >= 100
    assert tracking.median < math.radians(3.0)  # first-order lag of 50 ms behind an 8 Hz-filtered reference

    replay = read_demo(out)
    joints = replay["/robot/joints"]
    assert len(joints) == len(replay["/robot/goals"]) >= 100
    assert joints.t[0] >= plan.t[0] and joints.t[-1] <= plan.t[-1] + 0.3  # on the demonstration's clock
    assert np.all(np.isnan(joints.t_device))
    assert joints.meta["source"] == f"dynamixel:{bus.address}"
    k = len(joints) // 2  # what the motors reported is what was recorded
    assert np.abs(joints.data[k] - plan.at(joints.t[k])).max() < math.radians(20)
    sources = {replay[t].meta["source"].partition(":")[0]: len(replay[t]) for t in replay.topics
               if t.startswith("/robot/tactile")}
    assert sources.keys() == {"twintac", "fsr"} and min(sources.values()) >= 100

    merged = with_replay(demo_path, replay)
    assert "/human/keypoints" in merged and "/robot/tactile" in merged
    from t2r_toolkit.eval.evaluate import evaluate_demo

    evaluation = evaluate_demo(merged, leap)  # the existing fidelity path: reconstructed vs the robot's touch
    assert evaluation.fidelity is not None and evaluation.real is not None
    assert evaluation.frames == pytest.approx(2.0 * 30, abs=8)  # only the replayed span is scored
    # and the robot's measured touch against the human's, counted on the same frames
    from t2r_toolkit.eval.metrics import evaluate_contacts

    expected = evaluate_contacts(evaluation.real, evaluation.human, evaluation.t)
    assert evaluation.real_vs_human.row() == expected.row()
    # a replay that recorded only the fingertips (no FSR stream): one line naming what is missing
    from dataclasses import replace

    from t2r_toolkit.errors import T2RError

    fsr = [t for t in merged.topics if merged[t].meta.get("source", "").startswith("fsr:")]
    tips_only = replace(merged, streams={t: s for t, s in merged.streams.items() if t not in fsr})
    with pytest.raises(T2RError, match="the real robot's touch: region 'palm_1' reads fsr:0 but no fsr stream"):
        evaluate_demo(tips_only, leap)
    # the same from the command line: t2r eval DEMO --replay REPLAY prints both tables
    result = t2r("eval", str(demo_path), "--hand", "leap", "--replay", str(out))
    assert result.code == 0, result.err
    assert "Tactile fidelity: reconstructed vs the real robot's touch" in result.out
    assert "The real robot's touch vs the human's" in result.out
    bad = t2r("eval", str(demo_path), "--hand", "leap", "--replay", str(out), "--replay", str(out))
    assert bad.code == 2 and bad.err.strip() == ("error: --replay: 2 replay recordings for 1 demonstrations; give one "
                                                 "per DEMO")


def test_with_replay_refuses_a_plain_demo(demo_path):
    with pytest.raises(Exception, match="not a replay recording"):
        with_replay(demo_path, demo_path)


def test_replay_cli_prints_tracking_and_records_touch(demo_path, bus, tmp_path):
    out = tmp_path / "r.replay.mcap"
    with FsrEmulator(rate=100.0) as fsr:
        result = run_t2r("replay", str(demo_path), "--robot", f"dynamixel:{bus.address}", "--start", "0.5",
                         "--duration", "1", "--speed", "2", "--tactile", f"fsr:{fsr}", "--out", str(out))
    assert result.code == 0, result.err
    lines = result.out.splitlines()
    assert lines[0].startswith("plan: ") and "of pick_cube_pinch_1.mcap (kinematic:contact), played at speed 2" in lines[0]
    assert lines[1] == (f"leap_right on dynamixel:{bus.address}: 16 motors answered, torque on "
                        "(current_based_position, current limit 350 mA, control 100 Hz)")
    assert lines[2].startswith("approach: ") and "bus cycles (0 failed" in lines[2]
    assert lines[3].startswith("bus time per cycle (read + write): median ")
    assert lines[4].startswith("tracking error (measured - planned, ")
    assert lines[5] == "torque off (16/16 motors confirmed)"
    assert lines[6].startswith(f"recorded {out}: ") and "/robot/joints " in lines[6] and "/robot/tactile " in lines[6]
    assert not any(bus.torque(i) for i in range(16))
    replay = read_demo(out)
    assert replay.metadata["replay"]["of"] == demo_path.name and replay.metadata["replay"]["speed"] == 2
    assert replay.metadata["replay_result"]["torque_off_confirmed"] == 16
    assert replay["/robot/tactile"].meta["source"] == f"fsr:{fsr}"
    assert replay_path(demo_path) == demo_path.with_name("pick_cube_pinch_1.replay.mcap")


def _start_replay(demo_path, bus, out, *extra):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(os.getcwd()), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen([sys.executable, "-m", "t2r_toolkit.cli", "replay", str(demo_path), "--robot",
                             f"dynamixel:{bus.address}", "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    while len(bus.goals) < 16 * 30:  # torque on and the approach under way
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the replay never started"
        time.sleep(0.05)
    return proc


def test_sigterm_disables_torque(demo_path, bus, tmp_path):
    out = tmp_path / "term.replay.mcap"
    proc = _start_replay(demo_path, bus, out, "--duration", "6")
    assert all(bus.torque(i) for i in range(16))
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert stderr.splitlines()[-1] == (f"interrupted by SIGTERM: torque off (16/16 motors confirmed); "
                                       f"partial recording {out}")
    assert not any(bus.torque(i) for i in range(16))
    assert read_demo(out).metadata["replay_result"]["interrupted"] == "SIGTERM"


def test_a_motor_that_stops_answering_ends_the_replay_with_one_line(demo_path, bus, tmp_path):
    proc = _start_replay(demo_path, bus, tmp_path / "fault.replay.mcap", "--duration", "6")
    bus.set_fault("silent", 9)
    _, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 2
    errors = [line for line in stderr.splitlines() if not line.startswith("retargeting ")]
    assert errors == [(f"error: dynamixel:{bus.address}: motor 9 (joint '9') did not answer (no status packet) "
                       "(3 failed cycles in a row); torque disabled (15/16 motors confirmed)")]
    assert not any(bus.torque(i) for i in range(16) if i != 9)

"""Safety on the emulated LEAP bus, through dynamixel-sdk: limits and clamps as seen on the wire, the slow
approach, the watchdog, torque off on exit and on signals, bus faults ending in one-line safe stops."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from t2r_toolkit.robot import protocol as p
from t2r_toolkit.robot.base import RobotError, open_robot
from t2r_toolkit.robot.config import robot_config
from t2r_toolkit.robot.controller import HandController
from t2r_toolkit.robot.dryrun import DryRunRobot
from t2r_toolkit.robot.dynamixel import TickMap
from t2r_toolkit.robot.emulator import DynamixelBusEmulator
from t2r_toolkit.robot.safety import JointLimits
from t2r_toolkit.robot.signals import Interrupted, stop_on_signals


def _goals_by_motor(bus) -> dict[int, np.ndarray]:
    out: dict[int, list[int]] = {}
    for g in bus.goals:
        out.setdefault(g.id, []).append(g.value)
    return {i: np.array(v) for i, v in out.items()}


def _torque(bus) -> list[bool]:
    return [bus.torque(i) for i in range(16)]


def _until(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return False


def test_limits_and_the_velocity_clamp_hold_on_the_wire(leap, bus, robot):
    cfg = robot_config(leap)
    limits = JointLimits.from_hand(leap)
    ticks = TickMap.from_config(cfg)
    lo, hi = ticks.tick_range(limits.lower, limits.upper)
    approach_ticks = cfg.safety.approach_velocity / cfg.safety.control_hz * p.TICKS_PER_REV / (2 * np.pi)
    track_ticks = cfg.safety.max_velocity / cfg.safety.control_hz * p.TICKS_PER_REV / (2 * np.pi)
    q0 = np.full(16, 0.25)
    with HandController.for_robot(robot) as hand:
        assert all(_torque(bus))
        took = hand.move_to(q0)
        approach_end = len(bus.goals)
        for far, seconds in ((5.0, 0.7), (-5.0, 0.9)):  # far outside every limit, both ways, then NaN
            end = time.monotonic() + seconds  # the widest range, 2.9 rad, takes 0.49 s at 6 rad/s
            while time.monotonic() < end:
                hand.command(np.full(16, far))
                time.sleep(0.01)
        with pytest.raises(RobotError, match="expected 16 finite joint angles"):
            hand.command(np.full(16, np.nan))
    assert not any(_torque(bus))
    assert took >= 0.25 / cfg.safety.approach_velocity * 0.9  # the approach went at approach_velocity
    goals = _goals_by_motor(bus)
    approach = {i: v[: approach_end // 16] for i, v in goals.items()}
    for k, motor in enumerate(cfg.ids):
        v = goals[motor]
        assert v.min() >= lo[k] and v.max() <= hi[k], f"motor {motor}: goal outside [{lo[k]}, {hi[k]}] on the wire"
        assert v.max() == hi[k] and v.min() == lo[k]  # the targets beyond the limits were clipped, not dropped
        assert np.abs(np.diff(v)).max() <= np.ceil(track_ticks) + 1
        assert np.abs(np.diff(approach[motor])).max() <= np.ceil(approach_ticks) + 1


def test_the_watchdog_holds_then_disables_torque(leap, bus, robot):
    safety = robot_config(leap).safety.model_copy(update={"hold_after_s": 0.1, "torque_off_after_s": 0.5})
    hand = HandController.for_robot(robot, safety=safety)
    with hand:
        hand.move_to(np.full(16, 0.02))
        for k in range(20):
            hand.command(np.full(16, 0.02 + 0.01 * k))  # moving towards 0.21 rad
            last_command = time.monotonic()
            time.sleep(0.01)
        n_at_last = len(bus.goals)
        assert _until(lambda: not any(_torque(bus)), 3.0)
        tripped = time.monotonic() - last_command
        assert _until(lambda: hand.fault is not None, 1.0)  # set once the motors confirmed
        with pytest.raises(RobotError, match=r"^watchdog: no new command for 0\.[5-9]\d s \(limit 0\.5 s\); "
                                             r"torque disabled \(16/16 motors confirmed\)$"):
            hand.command(np.zeros(16))
    assert 0.5 <= tripped < 1.0
    after = _goals_by_motor(bus)[1][n_at_last // 16 + 12:]  # 0.1 s hold delay + margin: only held goals
    assert len(after) >= 20 and len(set(after.tolist())) == 1


@pytest.mark.parametrize("kind,what,confirmed", [("silent", "did not answer", 15),
                                                  ("corrupt", "sent a corrupt status packet", 15)])
def test_a_bus_fault_is_a_safe_stop_with_one_line(bus, robot, kind, what, confirmed):
    with HandController.for_robot(robot) as hand:
        hand.move_to(np.full(16, 0.05))
        bus.set_fault(kind, 5)
        with pytest.raises(RobotError) as err:
            for _ in range(300):
                hand.command(np.full(16, 0.05))
                time.sleep(0.01)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"dynamixel:{bus.address}: motor 5 (joint '5') {what}")
    assert message.endswith(f"(3 failed cycles in a row); torque disabled ({confirmed}/16 motors confirmed)")
    torque = _torque(bus)
    assert not any(torque[:5] + torque[6:])  # every motor that hears the bus is off
    assert torque[5] == (kind == "silent")  # a cut cable leaves its motor holding; a noisy one heard the off


def test_a_current_past_the_limit_stops(bus, robot):
    with HandController.for_robot(robot) as hand:
        hand.move_to(np.full(16, 0.05))
        bus.set_fault("overcurrent", 3)
        with pytest.raises(RobotError, match=r"joint '3' draws 700 mA, over 1\.5 x its 350 mA limit; torque disabled"):
            for _ in range(100):
                hand.command(np.full(16, 0.05))
                time.sleep(0.01)
    assert not any(_torque(bus))


def test_a_blocked_finger_presses_at_the_current_limit(leap, bus, robot):
    ticks = TickMap.from_config(robot_config(leap))
    bus.block(5, float(ticks.ticks(np.full(16, 0.2))[5]))
    with HandController.for_robot(robot) as hand:
        target = np.zeros(16)
        target[5] = 0.8
        hand.move_to(np.zeros(16))
        for _ in range(120):  # 0.8 rad at 6 rad/s, then pressing
            hand.command(target)
            time.sleep(0.01)
        state = hand.state
        assert hand.fault is None
    assert state.position[5] == pytest.approx(0.2, abs=2e-3)
    assert state.effort[5] == pytest.approx(0.350, abs=1e-3)  # saturated at the goal current, never above
    assert np.abs(np.delete(state.effort, 5)).max() < 0.01
    for field in (p.CURRENT_LIMIT, p.GOAL_CURRENT):
        assert {w.value for w in bus.writes if w.address == field.address} == {350}


def test_a_pose_outside_the_limits_is_refused_before_any_write(leap):
    q = np.zeros(16)
    q[0] = 1.5  # the side joint's limit is 1.047 rad
    emulator = DynamixelBusEmulator.for_hand(leap, joint_angles=q.tolist())
    with emulator as port:
        hand = HandController.for_robot(open_robot(f"dynamixel:{port}", leap))
        with pytest.raises(RobotError, match=r"^joint '0' is at 1\.500 rad, outside its limits \[-1\.047, 1\.047\] in "
                                             r"leap_right\.xml: check robot\.zero_offset"):
            hand.start()
        assert emulator.writes == []


def test_dry_run_writes_nothing(bus, robot):
    lines: list[str] = []
    with HandController.for_robot(DryRunRobot(robot, lines.append)) as hand:
        hand.move_to(np.full(16, 0.02))
    assert bus.writes == [] and not any(_torque(bus))
    goals = [line for line in lines if " goal [rad] " in line]
    assert len(goals) >= 3 and "| ticks 2051 2051" in goals[0]  # 0.005 rad (one approach step) past 2048
    assert lines[0].startswith("dry run: would configure dynamixel:") and lines[-1] == "dry run: would disable torque"


def test_missing_motor_and_missing_port(leap, bus):
    bus.set_fault("silent", 12)
    with pytest.raises(RobotError, match=r"motor\(s\) 12 did not answer a ping at 4000000 baud \(15 of 16 answered"):
        open_robot(f"dynamixel:{bus.address}", leap).open()
    with pytest.raises(RobotError, match=r"cannot open serial port '/nonexistent/tty'"):
        open_robot("dynamixel:/nonexistent/tty", leap).open()
    with pytest.raises(RobotError, match=r"unknown option\(s\) rate; valid: baud"):
        open_robot(f"dynamixel:{bus.address}?rate=3", leap)
    with pytest.raises(Exception, match=r"no robot named 'dynamixle'; registered: dynamixel"):
        open_robot("dynamixle:/dev/null", leap)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGHUP])
def test_a_signal_unwinds_to_torque_off(bus, robot, signum):
    with pytest.raises(Interrupted) as err, stop_on_signals(), HandController.for_robot(robot) as hand:
        hand.move_to(np.full(16, 0.02))
        assert all(_torque(bus))
        os.kill(os.getpid(), signum)
        time.sleep(5)  # interrupted here
    assert err.value.signum == signum and not any(_torque(bus))
    assert signal.getsignal(signal.SIGHUP) is signal.SIG_DFL  # the handlers were put back


def test_a_missing_sdk_names_the_pip_command(leap, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "dynamixel_sdk", None)  # as if not installed
    with pytest.raises(RobotError, match=r"^the Dynamixel driver needs the dynamixel-sdk package: "
                                         r"pip install dynamixel-sdk$"):
        open_robot("dynamixel:/dev/ttyUSB0", leap)

"""``t2r collect --robot``: the live loop's first hand mirrored on the emulated LEAP bus.

The bus is emulated in its own process (``t2r robots emulate leap --log``): an emulator thread in the test's own
process answers late while the collect loop holds the GIL, past the Dynamixel SDK's ~35 ms packet timeout on a
loaded machine. What the motors accepted is read back from the emulator's write log."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from t2r_toolkit.collect import CollectOptions, Collector
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.robot import protocol as p
from t2r_toolkit.robot.config import robot_config
from t2r_toolkit.robot.dynamixel import TickMap
from t2r_toolkit.robot.safety import JointLimits


@pytest.fixture
def bus_process(leap, tmp_path):
    """(port, write log) of LEAP's bus emulated by ``t2r robots emulate`` in a subprocess, stopped (SIGTERM) after
    the test."""
    log = tmp_path / "bus.jsonl"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [os.getcwd(), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen([sys.executable, "-m", "t2r_toolkit.cli", "robots", "emulate", "leap", "--log", str(log)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/"), proc.stderr.read() if proc.poll() is not None else port
        yield port, log
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=10)


def test_collect_mirrors_the_retargeted_hand_on_the_robot(leap, bus_process, tmp_path):
    port, log = bus_process
    opt = CollectOptions(hands=("leap",), sources=("synthetic:pick?seed=0",), out=tmp_path, duration=4.0, episodes=1,
                         robot=f"dynamixel:{port}")
    collector = Collector(opt)
    summaries = collector.run()
    assert summaries[0].kept and collector.mirror.updates > 50
    assert collector.mirror.controller.approached.is_set()  # 1.5 rad at 0.5 rad/s from the flat hand: about 3 s
    config = robot_config(leap)
    writes = [json.loads(line) for line in log.read_text().splitlines()]
    torque = {}
    for w in writes:
        if w["address"] == p.TORQUE_ENABLE.address:
            torque[w["id"]] = w["value"]
    assert sorted(torque) == sorted(config.ids) and not any(torque.values())  # the loop's end disabled torque
    ticks = TickMap.from_config(config)
    limits = JointLimits.from_hand(leap)
    lo, hi = ticks.tick_range(limits.lower, limits.upper)
    goal = {}  # per motor, its goals in arrival order (a sync write reaches all 16 together)
    for w in writes:
        if w["address"] == p.GOAL_POSITION.address:
            goal.setdefault(w["id"], []).append(w["value"])
    n = min(len(v) for v in goal.values())
    goals = np.array([goal[i][-n:] for i in config.ids]).T
    assert n > 50 and np.all(goals >= lo) and np.all(goals <= hi)
    # the robot went where the retargeter sent the simulated hand: the last goal is near the last recorded target
    demo = read_demo(tmp_path / "episode_001.mcap")
    label = next(t for t in demo.topics if t.startswith("/robot/") and t.endswith("/targets"))
    last_target = demo[label].data[-1, :16]
    assert np.abs(ticks.angles(goals[-1]) - last_target).max() < 0.15

"""``t2r collect --robot``: the live loop's first hand mirrored on the emulated LEAP bus."""

from __future__ import annotations

import numpy as np

from t2r_toolkit.collect import CollectOptions, Collector
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.robot.config import robot_config
from t2r_toolkit.robot.dynamixel import TickMap
from t2r_toolkit.robot.safety import JointLimits


def test_collect_mirrors_the_retargeted_hand_on_the_robot(leap, bus, tmp_path):
    opt = CollectOptions(hands=("leap",), sources=("synthetic:pick?seed=0",), out=tmp_path, duration=4.0, episodes=1,
                         robot=f"dynamixel:{bus.address}")
    collector = Collector(opt)
    summaries = collector.run()
    assert summaries[0].kept and collector.mirror.updates > 50
    assert collector.mirror.controller.approached.is_set()  # 1.5 rad at 0.5 rad/s from the flat hand: about 3 s
    assert not any(bus.torque(i) for i in range(16))  # the loop's end disabled torque
    ticks = TickMap.from_config(robot_config(leap))
    limits = JointLimits.from_hand(leap)
    lo, hi = ticks.tick_range(limits.lower, limits.upper)
    goals = np.array([g.value for g in bus.goals]).reshape(-1, 16)
    assert len(goals) > 50 and np.all(goals >= lo) and np.all(goals <= hi)
    # the robot went where the retargeter sent the simulated hand: the last goal is near the last recorded target
    demo = read_demo(tmp_path / "episode_001.mcap")
    label = next(t for t in demo.topics if t.startswith("/robot/") and t.endswith("/targets"))
    last_target = demo[label].data[-1, :16]
    assert np.abs(ticks.angles(goals[-1]) - last_target).max() < 0.15

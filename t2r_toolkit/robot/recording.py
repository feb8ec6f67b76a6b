"""A replay's recording: the robot's streams on the demonstration's clock, beside the demonstration.

    clock = DemoClock(t_first=plan.t[0], speed=0.5)      # wall_start is set when the trajectory starts
    with DemoWriter(replay_path("pick.mcap"), metadata=...) as writer:
        recording = ReplayRecording(writer, clock, robot.uri)   # HandController(on_cycle=recording.on_cycle)
    demo = with_replay("pick.mcap", "pick.replay.mcap")  # one Demo: the human's streams and the robot's

Every robot stream is written with ``t_host`` = its demonstration time ``t_first + speed * (wall - wall_start)``
and no device time, so `Demo` streams of both files share one clock; the wall-clock start and the speed are in
the ``replay`` metadata. The format is in ``docs/file-format.md``.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.types import ChannelsFrame

if TYPE_CHECKING:
    from t2r_toolkit.demo.format import DemoWriter
    from t2r_toolkit.demo.model import Demo
    from t2r_toolkit.robot.controller import Cycle

log = logging.getLogger(__name__)

REPLAY_SUFFIX = ".replay.mcap"
ROBOT_TOPICS = "/robot/"
"""Streams of a replay recording that `with_replay` adds to its demonstration."""


@dataclass
class DemoClock:
    """Wall time -> demonstration time: ``t_demo = t_first + speed * (wall - wall_start)`` (wall = `time.time`)."""

    t_first: float
    speed: float
    wall_start: float = math.nan

    def __call__(self, wall: float) -> float:
        start = self.wall_start if math.isfinite(self.wall_start) else wall
        return self.t_first + self.speed * (wall - start)


class ReplayRecording:
    """Writes a replay's robot streams on the demonstration's clock; safe to call from several threads.

    Topics: ``/robot/joints`` (+ ``joint_velocity``, ``joint_effort`` = motor current [A]) from the bus,
    ``/robot/goals`` (what went on the wire, after the safety rules), ``/robot/targets`` (the plan's target), and
    each tactile driver's ``/robot/tactile[/N]`` with its URI as the channel's ``source``. Nothing is written during
    the approach: it has no demonstration time.
    """

    def __init__(self, writer: DemoWriter, clock: DemoClock, robot_uri: str):
        self.writer = writer
        self.clock = clock
        self.robot_uri = robot_uri
        self.cycles: list[tuple[float, str, np.ndarray, np.ndarray | None]] = []
        """(t_demo, phase, measured position, target) per bus cycle."""
        self.bus_s: list[float] = []
        self._lock = threading.Lock()

    @property
    def playing(self) -> bool:
        """False during the approach: nothing is written before the trajectory's first target is reached."""
        return math.isfinite(self.clock.wall_start)

    def on_cycle(self, cycle: Cycle) -> None:
        with self._lock:
            self.bus_s.append(cycle.bus_s)
        if not self.playing:
            return
        t = self.clock(cycle.state.t_host)
        frame = replace(cycle.state, t_device=math.nan, t_host=t)
        self.writer.write_frame(frame, source=self.robot_uri)
        self.writer.write("/robot/goals", cycle.goal, t_host=t)
        if cycle.target is not None:
            self.writer.write("/robot/targets", cycle.target, t_host=t)
        with self._lock:
            self.cycles.append((t, cycle.phase, cycle.state.position.copy(), cycle.target))

    def on_tactile(self, frame: ChannelsFrame, uri: str) -> None:
        if not self.playing:
            return
        self.writer.write_frame(ChannelsFrame(t_device=math.nan, t_host=self.clock(frame.t_host),
                                              channels=frame.channels), source=uri)


class TactileReaders:
    """One thread per tactile driver (TwinTac, FSR URIs), each frame handed to ``on_frame(frame, uri)``."""

    def __init__(self, uris: Sequence[str], on_frame: Callable[[ChannelsFrame, str], None]):
        from t2r_toolkit.sensors.base import open_driver

        self.on_frame = on_frame
        self.drivers = []
        try:
            for uri in uris:
                driver = open_driver(uri)
                driver.open()
                self.drivers.append((uri, driver))
        except BaseException:
            self.close()
            raise
        self.frames = {uri: 0 for uri in uris}
        self.errors: dict[str, str] = {}
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._read, args=(uri, d), name=f"tactile {uri}", daemon=True)
                         for uri, d in self.drivers]
        for thread in self._threads:
            thread.start()

    def _read(self, uri: str, driver: Any) -> None:
        from t2r_toolkit.sensors.base import DeviceGone

        while not self._stop.is_set():
            try:
                frame = driver.read(timeout=0.1)
            except (DeviceGone, StopIteration) as exc:
                self.errors[uri] = str(exc) or "end of source"
                log.warning("%s: %s", uri, self.errors[uri])
                return
            if frame is not None:
                self.frames[uri] += 1
                self.on_frame(frame, uri)

    def close(self) -> None:
        if hasattr(self, "_stop"):
            self._stop.set()
            for thread in self._threads:
                thread.join(timeout=1.0)
        for _, driver in self.drivers:
            driver.close()




def replay_path(demo_path: str | Path) -> Path:
    """Where the replay of ``demo_path`` is written by default: beside it, ``NAME.replay.mcap``."""
    demo_path = Path(demo_path)
    return demo_path.with_name(demo_path.name.removesuffix(".mcap") + REPLAY_SUFFIX)


def with_replay(demo: Demo | str | Path, replay: Demo | str | Path) -> Demo:
    """``demo`` with the robot streams (``/robot/...``) of its replay recording added, and the replay's metadata
    under ``replay``: the input `t2r_toolkit.eval.evaluate.evaluate_demo` scores tactile fidelity on."""
    from t2r_toolkit.demo.reader import read_demo

    demo = demo if hasattr(demo, "streams") else read_demo(demo)
    replay = replay if hasattr(replay, "streams") else read_demo(replay)
    info = replay.metadata.get("replay")
    if not isinstance(info, dict):
        raise T2RError(f"{replay.path or 'replay'}: not a replay recording (no 'replay' metadata)")
    if demo.path is not None and info.get("of") not in (None, Path(demo.path).name):
        raise T2RError(f"{replay.path}: is the replay of {info.get('of')!r}, not of {Path(demo.path).name!r}")
    robot = {topic: s for topic, s in replay.streams.items() if topic.startswith(ROBOT_TOPICS)}
    clash = sorted(set(robot) & set(demo.streams))
    if clash:
        raise T2RError(f"{demo.path or 'demo'}: already has robot streams {', '.join(clash)}")
    return replace(demo, streams={**demo.streams, **robot}, metadata={**demo.metadata, "replay": info})

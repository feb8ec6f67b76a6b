"""Replay a recorded demonstration as if its devices were live: ``replay:FILE.mcap``.

Yields the frames of every frame stream in time order (the demo's best clock), rebuilt as the
`types.py` frames they were written from: a HandMotionFrame from ``/human/wrist`` +
``/human/keypoints`` (+ ``/human/ergonomics``), a TaxelFrame from ``/human/taxels``
(+ ``/human/imu``), ObjectPoseFrame, JointsFrame, ChannelsFrame. Topics written as bare arrays
(``/robot/targets``, ``/robot/contacts``, ...) have no frame type and are not replayed.
Recorded clocks are kept; ``restamp=True`` sets ``t_host`` to the replay time instead.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from t2r_toolkit.demo.format import FRAME_FIELDS, DemoError
from t2r_toolkit.demo.model import Demo, Stream
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.sensors.base import Driver, SensorError, truthy
from t2r_toolkit.types import Frame

log = logging.getLogger(__name__)

_FRAME_TYPES = {cls.__name__: cls for cls in FRAME_FIELDS}
_CONSTANT_TYPES = {"side": str, "sensor_type": int, "object_id": str}


@dataclass(frozen=True)
class _Group:
    """The streams of one frame source: primary field first, then optional fields."""

    cls: type
    primary: Stream
    secondary: dict[str, Stream]
    constants: dict[str, Any]


def frame_groups(demo: Demo) -> list[_Group]:
    """Group the demo's frame topics (channel metadata ``frame``/``group``/``field``) by source."""
    by_group: dict[str, dict[str, Stream]] = {}
    for stream in demo.streams.values():
        if stream.meta.get("frame") in _FRAME_TYPES and "field" in stream.meta:
            by_group.setdefault(stream.meta.get("group", stream.meta["frame"]), {})[stream.meta["field"]] = stream
    groups = []
    for fields in by_group.values():
        first = next(iter(fields.values()))
        cls = _FRAME_TYPES[first.meta["frame"]]
        primary_name = FRAME_FIELDS[cls][0][0]
        if primary_name not in fields:
            continue
        primary = fields.pop(primary_name)
        constants = {k: _CONSTANT_TYPES[k](v) for k, v in primary.meta.items() if k in _CONSTANT_TYPES}
        groups.append(_Group(cls, primary, fields, constants))
    return groups


def _frames(group: _Group) -> list[tuple[float, Frame]]:
    """(best time, frame) of every message of the group's primary stream."""
    p = group.primary
    primary_name = FRAME_FIELDS[group.cls][0][0]
    # secondary fields were written with the same clocks: match them by host time
    lookup: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, s in group.secondary.items():
        order = np.argsort(s.t_host, kind="stable")
        lookup[name] = (s.t_host[order], s.data[order])
    out = []
    for i in range(len(p)):
        kwargs = {primary_name: p.data[i], **group.constants}
        for name, (t_host, data) in lookup.items():
            j = int(np.searchsorted(t_host, p.t_host[i]))
            if j < len(t_host) and t_host[j] == p.t_host[i]:
                kwargs[name] = data[j]
        if group.cls.__name__ == "HandMotionFrame" and "keypoints" not in kwargs:
            continue  # a hand frame cut in half by a crash
        out.append((float(p.t[i]), group.cls(t_device=float(p.t_device[i]), t_host=float(p.t_host[i]), **kwargs)))
    return out


class ReplayDriver(Driver):
    """``replay:FILE.mcap``: the recorded frames of all streams in time order.

    Options: ``realtime`` (True: paced by the recorded timestamps from the moment of the first
    read; False: as fast as read), ``speed`` (1.0, realtime factor), ``restamp`` (False).
    """

    scheme = "replay"
    kind = "demo"
    emulator = None

    def __init__(self, target: str, **options: Any):
        super().__init__(target, **options)
        self.realtime = truthy(options.get("realtime", True))
        self.speed = float(options.get("speed", 1.0))
        if not self.speed > 0:
            raise SensorError(f"{self.uri}: speed must be positive, got {self.speed}")
        self.restamp = truthy(options.get("restamp", False))
        self._frames: list[Frame] = []
        self._times: list[float] = []
        self._next = 0
        self._start_wall = math.nan
        self._start_t = math.nan

    def _open_device(self) -> None:
        try:
            demo = read_demo(self.target)
        except DemoError as exc:
            raise SensorError(f"{self.uri}: {exc}") from None
        self.demo = demo
        items = []
        for group in frame_groups(demo):
            items.extend(_frames(group))
        items.sort(key=lambda item: item[0])  # stable: ties keep each stream's file order
        self._times = [t for t, _ in items]
        self._frames = [frame for _, frame in items]
        self._next = 0
        self._start_wall = math.nan
        self._start_t = self._times[0] if items else math.nan

    def _close_device(self) -> None:
        self._frames, self._times, self._next = [], [], 0

    def __len__(self) -> int:
        """Frames left to replay."""
        return len(self._frames) - self._next

    def _read(self, timeout: float | None) -> Frame | None:
        if self._next >= len(self._frames):
            raise StopIteration
        t, frame = self._times[self._next], self._frames[self._next]
        if self.realtime:
            now = time.monotonic()
            if math.isnan(self._start_wall):
                self._start_wall = now
            wait = self._start_wall + (t - self._start_t) / self.speed - now
            if timeout is not None and wait > timeout:
                time.sleep(max(0.0, timeout))
                return None
            if wait > 0:
                time.sleep(wait)
        self._next += 1
        self.stats.bytes += sum(getattr(frame, f).nbytes for f, _ in FRAME_FIELDS[type(frame)]
                                if getattr(frame, f) is not None)
        if self.restamp:
            frame = replace(frame, t_host=time.time())
        return frame

    def accept(self, frame: Frame, stream: str = "") -> bool:
        """Order checks per frame type and source: device clocks of different devices never compare."""
        constant = next((getattr(frame, k) for k in _CONSTANT_TYPES if hasattr(frame, k)), "")
        key = stream or f"{type(frame).__name__}:{constant}"
        return super().accept(frame, key)

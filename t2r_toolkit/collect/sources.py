"""Live sources: one thread per driver keeping the newest frame of each stream (`Source`), and the glove's
live binarisation (`LiveTouch`)."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from t2r_toolkit.collect.options import KINDS
from t2r_toolkit.hands.spec import HUMAN_REGIONS
from t2r_toolkit.sensors.base import DeviceGone, Driver
from t2r_toolkit.types import Frame, ObjectPoseFrame

log = logging.getLogger(__name__)


# -- sources ----------------------------------------------------------------------------------------------
@dataclass
class StreamState:
    """One frame kind of one source, as the tick sees it (arrival times on `time.monotonic`)."""

    name: str
    frame: Frame | None = None
    arrival: float = math.nan
    frames: int = 0
    """Frames so far (also the key that tells a new frame from the last one)."""
    intervals: deque = field(default_factory=lambda: deque(maxlen=50))
    stale: bool = False
    stale_events: int = 0
    stale_since: float = math.nan
    period: float = math.nan
    """Median of the recent intervals between arrivals [s] (NaN before two frames)."""


class Source:
    """A driver read in its own thread into latest-value slots, one `StreamState` per frame kind."""

    def __init__(self, driver: Driver, uri: str, on_frame: Callable[[Frame, str], None]):
        self.driver, self.uri, self._on_frame = driver, uri, on_frame
        self.streams: dict[str, StreamState] = {}
        self.poses: deque = deque(maxlen=8)
        """Recent ``(arrival, (7,) pose)`` of the object-pose stream."""
        self.ended: str | None = None
        self.silent = False
        """No frame at all since the start (reported once as stale)."""
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"collect {uri}", daemon=True)

    @property
    def metadata(self) -> Mapping[str, Any]:
        """What the source knows about the scene (task, object, seed, layout, thresholds), if anything."""
        meta = getattr(self.driver, "metadata", None)
        if not isinstance(meta, Mapping):
            meta = getattr(getattr(self.driver, "demo", None), "metadata", None)
        return meta if isinstance(meta, Mapping) else {}

    def start(self) -> None:
        self._thread.start()

    def request_stop(self) -> None:
        """Ask the thread to end after its current read (at most 0.1 s)."""
        self._stop.set()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                try:
                    frame = self.driver.read(timeout=0.1)
                except StopIteration:
                    self.ended = "ended"
                    return
                except DeviceGone as exc:
                    self.driver.stats.count(f"device gone: {exc}")
                    self.ended = f"device gone: {exc}"
                    return
                except Exception as exc:  # noqa: BLE001 - a driver bug must not stop the other sources
                    self.driver.stats.count(f"driver error: {type(exc).__name__}: {exc}")
                    self.ended = f"driver error: {type(exc).__name__}: {exc}"
                    return
                if frame is not None:
                    self._take(frame, time.monotonic())
        finally:
            if self.ended:
                (log.info if self.ended == "ended" else log.warning)("%s: %s", self.uri, self.ended)
            try:
                self.driver.close()
            except Exception as exc:  # noqa: BLE001 - closing must not hide the data already read
                log.warning("%s: close failed: %s", self.uri, exc)

    def _take(self, frame: Frame, arrival: float) -> None:
        kind = KINDS.get(type(frame), type(frame).__name__)
        with self.lock:
            s = self.streams.get(kind)
            if s is None:
                s = self.streams[kind] = StreamState(kind)
            if s.frames:
                s.intervals.append(arrival - s.arrival)
                ordered = sorted(s.intervals)
                s.period = ordered[len(ordered) // 2]
            s.frame, s.arrival = frame, arrival
            s.frames += 1
            if isinstance(frame, ObjectPoseFrame) and np.all(np.isfinite(frame.pose)):
                self.poses.append((arrival, np.asarray(frame.pose, float)))
        self._on_frame(frame, self.uri)

    def latest(self, kind: str) -> tuple[Frame | None, int, float]:
        """The newest frame of ``kind``, its sequence number and arrival time."""
        with self.lock:
            s = self.streams.get(kind)
            return (None, 0, math.nan) if s is None else (s.frame, s.frames, s.arrival)


def pose_at(samples: Sequence[tuple[float, np.ndarray]], t: float) -> np.ndarray:
    """The pose at ``t``: interpolated between the samples around it (slerp), held after the newest."""
    from t2r_toolkit.geometry import slerp

    if t >= samples[-1][0] or len(samples) == 1:
        return samples[-1][1].copy()
    if t <= samples[0][0]:
        return samples[0][1].copy()
    for (t0, p0), (t1, p1) in zip(samples, list(samples)[1:]):
        if t0 <= t <= t1:
            a = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
            out = np.empty(7)
            out[:3] = p0[:3] + a * (p1[:3] - p0[:3])
            out[3:] = slerp(p0[None, 3:], p1[None, 3:], np.array([a]))[0]
            return out
    return samples[-1][1].copy()


# -- human touch ------------------------------------------------------------------------------------------
class LiveTouch:
    """The glove's binary touch per human region (T1..P4), with thresholds from the source or calibrated live on
    the first ``layout.calibration.window_frames`` frames (the glove unloaded at the start, as the paper does)."""

    def __init__(self, layout, thresholds=None):
        self.layout = layout
        self.thresholds = thresholds
        self.source = "metadata" if thresholds is not None else "calibrating"
        self._frames: list[np.ndarray] = []
        self.need = int(layout.calibration.window_frames)

    def update(self, taxels: np.ndarray) -> np.ndarray:
        from t2r_toolkit.sensors.layout import binarize, calibrate_thresholds

        if self.thresholds is None:
            self._frames.append(np.asarray(taxels))
            if len(self._frames) < self.need:
                return np.zeros(len(HUMAN_REGIONS), bool)
            self.thresholds = calibrate_thresholds(self.layout, np.stack(self._frames))
            self.source, self._frames = "calibrated live", []
        return binarize(self.layout, np.asarray(taxels)[None], self.thresholds)[0]

    def metadata(self) -> dict | None:
        th = self.thresholds
        if th is None:
            return None
        return {"groups": dict(th.groups), "regions": dict(th.regions),
                "baseline": None if th.baseline is None else th.baseline.tolist()}



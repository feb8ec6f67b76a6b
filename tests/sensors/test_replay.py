"""Replay: the recorded frames of every stream, in time order, optionally paced in real time."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from t2r_toolkit.demo.format import DemoWriter
from t2r_toolkit.sensors.base import SensorError, open_driver
from t2r_toolkit.sensors.replay import ReplayDriver
from t2r_toolkit.types import HandMotionFrame, ObjectPoseFrame, TaxelFrame


def _record(path, seconds: float = 0.5, start: float = 2000.0) -> list:
    """Hands at 90 Hz, taxels at 100 Hz (with a device clock), poses at 30 Hz; returns the frames written."""
    rng = np.random.default_rng(7)
    frames = []
    for k in range(int(seconds * 90)):
        frames.append(HandMotionFrame(t_device=math.nan, t_host=start + k / 90, wrist=np.r_[rng.normal(size=3), 1, 0, 0, 0],
                                      keypoints=rng.normal(size=(21, 3)), side="left",
                                      ergonomics=rng.normal(size=20) if k % 3 == 0 else None))
    for k in range(int(seconds * 100)):  # device clock = host - 0.004 (a constant latency)
        frames.append(TaxelFrame(t_device=start + k / 100 - 0.004, t_host=start + k / 100,
                                 taxels=rng.integers(0, 256, 256, dtype=np.uint8), sensor_type=1))
    for k in range(int(seconds * 30)):
        frames.append(ObjectPoseFrame(t_device=math.nan, t_host=start + k / 30 + 0.001,
                                      pose=np.r_[rng.normal(size=3), 0, 1, 0, 0], object_id="cube"))
    frames.sort(key=lambda f: f.t_host)
    with DemoWriter(path) as w:
        for f in frames:
            w.write_frame(f)
            w.write("/robot/contacts", np.zeros(8, bool), t_host=f.t_host)  # no frame type: not replayed
    return frames


def _same(a, b) -> bool:
    if type(a) is not type(b) or a.t_host != b.t_host:
        return False
    if not (a.t_device == b.t_device or (math.isnan(a.t_device) and math.isnan(b.t_device))):
        return False
    for name in ("wrist", "keypoints", "ergonomics", "taxels", "pose", "side", "sensor_type", "object_id"):
        x, y = getattr(a, name, None), getattr(b, name, None)
        if (x is None) != (y is None) or (x is not None and not np.array_equal(x, y)):
            return False
    return True


def test_replay_yields_every_frame_in_time_order(tmp_path):
    path = tmp_path / "demo.mcap"
    written = _record(path)
    with open_driver(f"replay:{path}", realtime=False) as drv:
        assert isinstance(drv, ReplayDriver) and drv.kind == "demo"
        assert len(drv) == len(written)
        frames = list(drv)
    assert len(frames) == len(written) == drv.stats.frames
    # order by the best clock: the taxels' device clock moved onto the host epoch, here = t_host
    times = [f.t_host for f in frames]
    assert times == sorted(times)
    assert drv.stats.out_of_order == 0 and drv.stats.duplicates == 0
    # the same frames, bit for bit (ties between streams may come in either order)
    key = lambda f: (f.t_host, type(f).__name__)
    for a, b in zip(sorted(written, key=key), sorted(frames, key=key)):
        assert _same(a, b), (a, b)
    assert sum(isinstance(f, HandMotionFrame) and f.ergonomics is not None for f in frames) == 15


def test_realtime_replay_is_paced_by_the_timestamps(tmp_path):
    path = tmp_path / "demo.mcap"
    written = _record(path, seconds=0.3)
    t_first = min(f.t_host for f in written)
    with ReplayDriver(str(path), realtime=True) as drv:
        start = time.monotonic()
        lags = []
        for f in drv:
            lags.append((time.monotonic() - start) - (f.t_host - t_first))
        elapsed = time.monotonic() - start
    assert 0.27 <= elapsed < 1.0
    assert min(lags) >= -0.002  # never early
    assert np.median(lags) < 0.01  # and on time (a loaded CI machine may delay a few frames)


def test_realtime_read_times_out_before_the_next_frame(tmp_path):
    path = tmp_path / "two.mcap"
    with DemoWriter(path) as w:
        for t in (10.0, 10.2):
            w.write_frame(ObjectPoseFrame(t_device=math.nan, t_host=t, pose=np.r_[0, 0, 0, 1.0, 0, 0, 0]))
    with ReplayDriver(str(path), realtime=True) as drv:
        start = time.monotonic()
        assert drv.read(timeout=0.05).t_host == 10.0  # the first frame is due at once
        assert drv.read(timeout=0.05) is None  # the second is due 0.2 s later
        assert drv.read(timeout=1.0).t_host == 10.2
        assert 0.19 <= time.monotonic() - start < 0.5
        with pytest.raises(StopIteration):
            drv.read(timeout=0.05)


def test_restamp_sets_the_host_clock_to_now(tmp_path):
    path = tmp_path / "demo.mcap"
    _record(path, seconds=0.1)
    with ReplayDriver(str(path), realtime=False, restamp=True) as drv:
        f = drv.read()
    assert abs(f.t_host - time.time()) < 1.0


def test_a_missing_file_is_a_sensor_error(tmp_path):
    with pytest.raises(SensorError, match="nope.mcap"):
        ReplayDriver(str(tmp_path / "nope.mcap")).open()

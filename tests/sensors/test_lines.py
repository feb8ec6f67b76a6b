"""TwinTac and FSR line drivers: line decoding at any chunking, malformed lines, and the emulators over a pty."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from t2r_toolkit.sensors.base import DeviceGone, SensorError, open_driver
from t2r_toolkit.sensors.lines import FsrDriver, FsrEmulator, TwinTacDriver, TwinTacEmulator
from t2r_toolkit.types import ChannelsFrame


def decoder(cls, **options):
    """A driver that is fed bytes directly (no port): what it does with what a port would deliver."""
    driver = cls("/dev/unused", **options)
    driver._reset()
    return driver


def feed(driver, *chunks: bytes) -> list[ChannelsFrame]:
    return [f for chunk in chunks for f in driver._decode(chunk, 1.0)]


# -- decoding lines -------------------------------------------------------------------------------------
def test_twintac_lines_decode_and_the_first_partial_line_is_discarded():
    d = decoder(TwinTacDriver)
    frames = feed(d, b"3 4 5 6 7 8\r\n", b"1 2 3 4 5 6 7 8\r\n10.5 -2 3e2 4 5 6 7 8.25\n\n")
    assert [f.channels.tolist() for f in frames] == [[1, 2, 3, 4, 5, 6, 7, 8], [10.5, -2, 300, 4, 5, 6, 7, 8.25]]
    assert all(math.isnan(f.t_device) and f.t_host == 1.0 for f in frames)
    assert d.stats.corrupt == 0 and d.stats.errors == {}


@pytest.mark.parametrize(("line", "reason"), [
    (b"1 2 3 4 5 6 7", "wrong channel count"),
    (b"1 2 3 4 5 6 7 8 9", "wrong channel count"),
    (b"1 2 3 4 5 6 7 x", "non-numeric value"),
    (b"1 2 3 4 5 6 7 inf", "non-finite value"),
    (b"t=soon 1 2 3 4 5 6 7 8", "bad timestamp"),
    (b"1 2 3 \xff 5 6 7 8", "non-ASCII line"),
])
def test_malformed_twintac_line_is_counted_and_skipped(line, reason):
    d = decoder(TwinTacDriver)
    frames = feed(d, b"\n1 1 1 1 1 1 1 1\n" + line + b"\n2 2 2 2 2 2 2 2\n")
    assert [f.channels[0] for f in frames] == [1, 2]
    assert d.stats.corrupt == 1 and d.stats.errors == {reason: 1}


@pytest.mark.parametrize(("line", "reason"), [
    (b"10,20,1024", "value out of range"),
    (b"10,-1,30", "value out of range"),
    (b"10,20.5,30", "non-integer value"),
    (b"10,20", "wrong channel count"),
    (b"10,,30", "non-integer value"),
])
def test_malformed_fsr_line_is_counted_and_skipped(line, reason):
    d = decoder(FsrDriver)
    frames = feed(d, b"\n0,512,1023\n" + line + b"\n1, 2 ,3\r\n")
    assert [f.channels.tolist() for f in frames] == [[0, 512, 1023], [1, 2, 3]]
    assert d.channels == 3  # from the first good line
    assert d.stats.corrupt == 1 and d.stats.errors == {reason: 1}


def test_fsr_channel_count_is_the_first_two_good_lines_agree_on():
    d = decoder(FsrDriver)
    assert feed(d, b"\n1,2,3,4,5\n") == []  # held until a second line agrees
    frames = feed(d, b"1,2,3\n7,8,9\n4,5\n")
    assert [f.channels.tolist() for f in frames] == [[1, 2, 3], [7, 8, 9]] and d.channels == 3
    assert d.stats.corrupt == 2 and d.stats.errors == {"wrong channel count": 2}


def test_fsr_channel_count_can_be_pinned_and_timestamps_are_read():
    d = decoder(FsrDriver, channels=4)
    frames = feed(d, b"\nt=1.5,1,2,3\nt=2.25,1,2,3,4\n5,6,7,8\n")
    assert [(f.t_device, f.channels.tolist()) for f in frames[:1]] == [(2.25, [1, 2, 3, 4])]
    assert math.isnan(frames[1].t_device) and frames[1].t == frames[1].t_host
    assert d.stats.errors == {"wrong channel count": 1}


def test_an_endless_line_is_dropped_without_growing_the_buffer():
    d = decoder(TwinTacDriver)
    feed(d, b"\n")
    for _ in range(5):
        assert feed(d, b"9" * 1000) == []
    assert d.stats.errors == {"line too long": 1}
    frames = feed(d, b"999 tail of the long line\n1 2 3 4 5 6 7 8\n")
    assert [f.channels[0] for f in frames] == [1] and d.stats.corrupt == 1


@settings(max_examples=100, deadline=None)
@given(values=st.lists(st.lists(st.integers(0, 1023), min_size=3, max_size=3), min_size=1, max_size=30),
       bad=st.sets(st.integers(0, 29)), data=st.data())
def test_fsr_lines_split_anywhere_decode_the_same(values, bad, data):
    lines = [",".join(map(str, v)) if i not in bad else "oops" for i, v in enumerate(values)]
    stream = ("junk\r\n" + "\r\n".join(lines) + "\r\n").encode()
    cuts = sorted(data.draw(st.sets(st.integers(1, len(stream) - 1), max_size=25)))
    d = decoder(FsrDriver, channels=3)
    frames = feed(d, *(stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)))
    good = [v for i, v in enumerate(values) if i not in bad]
    assert [f.channels.tolist() for f in frames] == good
    assert d.stats.corrupt == len(values) - len(good)


# -- options --------------------------------------------------------------------------------------------
def test_options_from_the_query_string_and_keywords_are_checked():
    d = TwinTacDriver("/dev/ttyUSB0?channels=6&baud=9600")
    assert (d.path, d.channels, d.baud, d.read_timeout) == ("/dev/ttyUSB0", 6, 9600, 0.05)
    assert FsrDriver("/dev/ttyACM0").baud == 115200 and FsrDriver("/dev/ttyACM0").channels is None
    with pytest.raises(SensorError, match="unknown option 'chanels'; valid options: baud, channels, read_timeout"):
        TwinTacDriver("/dev/ttyUSB0", chanels=4)
    with pytest.raises(SensorError, match="must be positive"):
        FsrDriver("/dev/ttyACM0?channels=0")
    with pytest.raises(SensorError, match="not KEY=VALUE"):
        FsrDriver("/dev/ttyACM0?channels")


# -- the emulators over a real pseudo-terminal -----------------------------------------------------------
def read_until_done(driver, emulator, limit_s: float = 15.0) -> list:
    frames, deadline = [], time.monotonic() + limit_s
    while time.monotonic() < deadline:
        frame = driver.read(timeout=0.2)
        if frame is not None:
            frames.append(frame)
        elif emulator.wait(0):
            return frames
    raise AssertionError("emulator did not finish")


def sample_index(frames: list, emulator) -> list[int]:
    """The k of each decoded frame: the frames must equal, bit for bit, a contiguous run of the good lines sent."""
    sent = [emulator.sample(k).tobytes() for k in emulator.sent]
    got = [f.channels.tobytes() for f in frames]
    for start in range(len(sent) - len(got) + 1):
        if sent[start:start + len(got)] == got:
            return emulator.sent[start:start + len(got)]
    raise AssertionError("the decoded frames are not a run of the lines sent")


@pytest.mark.parametrize(("scheme", "cls", "reasons"), [
    ("twintac", TwinTacEmulator, {"wrong channel count", "non-numeric value", "non-finite value"}),
    ("fsr", FsrEmulator, {"wrong channel count", "non-integer value", "value out of range"}),
])
def test_driver_decodes_its_emulator_exactly_and_counts_bad_lines(scheme, cls, reasons):
    n, every = 300, 7
    emu = cls(rate=0, frames=n, seed=2, bad_line_every=every)
    path = emu.start()
    try:
        with open_driver(f"{scheme}:{path}") as sensor:
            frames = read_until_done(sensor, emu)
            stats = sensor.stats
    finally:
        emu.stop()
    ks = sample_index(frames, emu)
    assert ks == emu.sent[emu.sent.index(ks[0]):] and len(ks) > 200
    assert all(np.array_equal(f.channels, emu.sample(k)) for f, k in zip(frames, ks))
    assert all(f.channels.shape == (emu.channels,) for f in frames)
    bad_after = sum(emu.is_bad(k) for k in range(ks[0] + 1, n))
    assert bad_after <= stats.corrupt <= bad_after + 1
    assert reasons <= set(stats.errors) <= reasons | {"bad timestamp", "non-ASCII line"}


def test_fsr_emulator_writes_crlf_csv_of_10_bit_ints_and_twintac_spaced_tenths():
    fsr, tt = FsrEmulator(seed=1), TwinTacEmulator(seed=1)
    values = np.stack([fsr.sample(k) for k in range(300)])
    assert values.min() >= 0 and values.max() <= 1023 and values.max() > 500 and (values == values.round()).all()
    assert fsr._chunk(0) == (",".join(str(int(v)) for v in fsr.sample(0)) + "\r\n").encode()
    assert tt.line(0).split(" ") == [f"{v:.1f}" for v in tt.sample(0)] and len(tt.sample(0)) == 8


def test_timestamps_become_device_time():
    emu = TwinTacEmulator(rate=0, frames=80, seed=4, timestamps=True)
    path = emu.start()
    try:
        with open_driver(f"twintac:{path}") as sensor:
            frames = read_until_done(sensor, emu)
    finally:
        emu.stop()
    ks = sample_index(frames, emu)
    assert [f.t_device for f in frames] == [emu.t_device(k) for k in ks]
    assert all(f.t == f.t_device for f in frames) and np.all(np.diff([f.t for f in frames]) > 0)


def test_device_vanishing_mid_stream_ends_iteration_with_every_frame_intact():
    emu = FsrEmulator(rate=1000, seed=6)
    path = emu.start()
    try:
        with open_driver(f"fsr:{path}?read_timeout=0.02") as sensor:
            frames = [sensor.read(timeout=2.0) for _ in range(30)]
            emu.stop()
            frames += list(sensor)
            assert any(key.startswith("device gone") for key in sensor.stats.errors)
            with pytest.raises(DeviceGone):
                sensor.read(timeout=0.5)
    finally:
        emu.stop()
    ks = sample_index(frames, emu)
    assert len(ks) >= 30 and ks == emu.sent[emu.sent.index(ks[0]):][:len(ks)]

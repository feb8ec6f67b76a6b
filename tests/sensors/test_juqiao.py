"""Juqiao glove: the cadence-locked parser on crafted streams, and the driver against its emulator over a pty."""

from __future__ import annotations

import itertools
import math
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from t2r_toolkit.sensors.base import DeviceGone, SensorError, open_driver
from t2r_toolkit.sensors.juqiao import (
    RIGHT_BEND,
    RIGHT_SLOTS,
    SYNC,
    JuqiaoDriver,
    JuqiaoEmulator,
    JuqiaoParser,
    encode_packets,
    encode_sample,
)

LAYOUT = Path(__file__).resolve().parents[2] / "t2r_toolkit" / "sensors" / "layouts" / "juqiao_right.toml"


# -- crafted samples ----------------------------------------------------------------------------------
def random_sample(rng: np.random.Generator, sync_in_data: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Full-range random taxels (many 0xAA), the sync pattern planted in both halves, a unit quaternion."""
    taxels = rng.integers(0, 256, 256, dtype=np.uint8)
    taxels[rng.choice(256, 20, replace=False)] = 0xAA
    if sync_in_data:
        for half in (0, 128):
            at = half + int(rng.integers(0, 118))  # not in the last 5 bytes of a packet
            taxels[at:at + 5] = (0xAA, 0x55, 0x03, 0x99, 0x00)
    if taxels[127] in (0xAA, 0x55, 0x03):  # no sync prefix/suffix straddling the 0x01 packet's end
        taxels[127] = 0x10
    imu = rng.normal(size=4)
    return taxels, (imu / np.linalg.norm(imu)).astype(np.float32)


def same(frame, taxels: np.ndarray, imu: np.ndarray, sensor_type: int = 2) -> bool:
    """Bit-for-bit equality of a decoded frame and what was encoded."""
    return (frame.taxels.dtype == np.uint8 and frame.taxels.tobytes() == taxels.tobytes()
            and frame.imu_wxyz.astype(np.float32).tobytes() == imu.tobytes()
            and np.array_equal(frame.imu_wxyz, imu.astype(np.float64)) and frame.sensor_type == sensor_type)


def decode(stream: bytes, cuts: list[int] | None = None) -> tuple[list, JuqiaoParser]:
    parser = JuqiaoParser()
    bounds = [0, *sorted(cuts or []), len(stream)]
    frames = [f for a, b in itertools.pairwise(bounds) for f in parser.feed(stream[a:b])]
    return frames, parser


def counters(parser: JuqiaoParser) -> dict:
    s = parser.stats
    return {"dropped": s.dropped, "corrupt": s.corrupt, "resyncs": s.resyncs, "errors": dict(s.errors)}


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


# -- the parser -----------------------------------------------------------------------------------------
def test_round_trip_is_bit_exact_with_sync_patterns_in_the_data(rng):
    samples = [random_sample(rng) for _ in range(300)]
    frames, parser = decode(b"".join(encode_sample(t, q) for t, q in samples))
    assert len(frames) == len(samples)
    assert all(same(f, t, q) for f, (t, q) in zip(frames, samples))
    assert all(math.isnan(f.t_device) for f in frames)
    assert counters(parser) == {"dropped": 0, "corrupt": 0, "resyncs": 0, "errors": {}}


def test_packets_have_the_documented_layout(rng):
    taxels, imu = random_sample(rng)
    first, second = encode_packets(taxels, imu, sensor_type=1)
    assert (len(first), len(second)) == (134, 150)
    assert first[:6] == SYNC + b"\x01\x01" and second[:6] == SYNC + b"\x02\x01"
    assert first[6:] == taxels[:128].tobytes() and second[6:134] == taxels[128:].tobytes()
    assert np.array_equal(np.frombuffer(second[134:], "<f4"), imu)
    with pytest.raises(ValueError):
        encode_sample(taxels.astype(np.int16), imu)
    with pytest.raises(ValueError):
        encode_sample(taxels[:128], imu)


def test_a_split_sync_or_header_waits_for_the_rest(rng):
    taxels, imu = random_sample(rng)
    stream = encode_sample(taxels, imu) * 2
    for cut in (1, 2, 3, 4, 5, 6, 133, 134, 135, 139, 140, 283, 284, 285):
        frames, parser = decode(stream, [cut])
        assert len(frames) == 2 and all(same(f, taxels, imu) for f in frames), cut
        assert parser.stats.errors == {}, cut


def test_byte_by_byte_equals_one_feed(rng):
    stream = b"junk\xaa\x55" + b"".join(encode_sample(*random_sample(rng)) for _ in range(20))
    whole, p1 = decode(stream)
    single, p2 = decode(stream, list(range(1, len(stream))))
    assert len(whole) == 20
    assert [f.taxels.tobytes() for f in single] == [f.taxels.tobytes() for f in whole]
    assert counters(p1) == counters(p2) == {"dropped": 0, "corrupt": 0, "resyncs": 0, "errors": {"garbage bytes": 6}}


def test_garbage_is_counted_byte_exact_and_every_sample_survives(rng):
    samples = [random_sample(rng) for _ in range(12)]
    lead = b"\x99\xaa\x55\x03\x01\x02tail of a packet"
    bursts = [bytes(rng.integers(0, 256, n, dtype=np.uint8)) for n in (1, 7, 33)]
    fake = SYNC + b"\x01\x02" + b"cut short"  # looks like a packet start: a cut packet
    stream = lead + encode_sample(*samples[0])
    for i, (t, q) in enumerate(samples[1:], 1):
        if i in (3, 6, 9):
            stream += bursts[(i // 3) - 1]
        if i == 11:
            stream += fake
        stream += encode_sample(t, q)
    frames, parser = decode(stream)
    assert len(frames) == len(samples) and all(same(f, t, q) for f, (t, q) in zip(frames, samples))
    assert parser.stats.errors["garbage bytes"] == len(lead) + sum(map(len, bursts)) + len(fake)
    assert parser.stats.resyncs == 4  # three bursts and the cut packet; the start is not a resync
    assert parser.stats.errors["lost sync"] == 3
    assert parser.stats.errors["truncated packet"] == parser.stats.corrupt == 1
    assert parser.stats.dropped == 0


def test_unmatched_second_half_is_dropped(rng):
    s = [random_sample(rng) for _ in range(3)]
    stream = encode_sample(*s[0]) + encode_packets(*s[1])[1] + encode_sample(*s[2])
    frames, parser = decode(stream)
    assert len(frames) == 2 and same(frames[0], *s[0]) and same(frames[1], *s[2])
    assert parser.stats.dropped == 1 and parser.stats.errors == {"unmatched 0x02 half": 1}


def test_unmatched_first_half_is_dropped(rng):
    s = [random_sample(rng) for _ in range(3)]
    stream = encode_sample(*s[0]) + encode_packets(*s[1])[0] + encode_sample(*s[2])
    frames, parser = decode(stream)
    assert len(frames) == 2 and same(frames[0], *s[0]) and same(frames[1], *s[2])
    assert parser.stats.dropped == 1 and parser.stats.errors == {"unmatched 0x01 half": 1}


def test_second_half_of_another_sensor_type_does_not_pair(rng):
    s = [random_sample(rng) for _ in range(2)]
    stream = encode_packets(*s[0], sensor_type=2)[0] + encode_packets(*s[0], sensor_type=1)[1] + encode_sample(*s[1])
    frames, parser = decode(stream)
    assert len(frames) == 1 and same(frames[0], *s[1])
    assert parser.stats.errors == {"unmatched 0x02 half": 1, "unmatched 0x01 half": 1}


def test_two_gloves_interleaved_on_one_stream_pair_by_sensor_type(rng):
    left, right = random_sample(rng), random_sample(rng)
    l1, l2 = encode_packets(*left, sensor_type=1)
    r1, r2 = encode_packets(*right, sensor_type=2)
    frames, parser = decode(l1 + r1 + l2 + r2 + r1 + r2)
    assert [f.sensor_type for f in frames] == [1, 2, 2]
    assert same(frames[0], *left, 1) and same(frames[1], *right, 2) and same(frames[2], *right, 2)
    assert parser.stats.errors == {}


@pytest.mark.parametrize("half", [0, 1])
@pytest.mark.parametrize("cut", [1, 2, 3, 4, 5, 6, 7, 40, 127])
def test_truncated_packet_is_rejected_and_its_neighbours_survive(rng, half, cut):
    s = [random_sample(rng) for _ in range(4)]
    packets = list(encode_packets(*s[1]))
    packets[half] = packets[half][:-cut]
    stream = encode_sample(*s[0]) + b"".join(packets) + encode_sample(*s[2]) + encode_sample(*s[3])
    frames, parser = decode(stream)
    assert [f.taxels.tobytes() for f in frames] == [s[0][0].tobytes(), s[2][0].tobytes(), s[3][0].tobytes()]
    assert all(same(f, *x) for f, x in zip(frames, (s[0], s[2], s[3])))
    assert parser.stats.corrupt == parser.stats.errors["truncated packet"] == 1
    assert parser.stats.resyncs == 1
    assert parser.stats.dropped == 1  # the other half of sample 1


def test_bad_header_where_a_packet_must_start_is_corrupt(rng):
    s = [random_sample(rng) for _ in range(3)]
    bad = bytearray(encode_packets(*s[1])[0])
    bad[4] = 0x07  # order byte
    stream = encode_sample(*s[0]) + bytes(bad) + encode_packets(*s[1])[1] + encode_sample(*s[2])
    frames, parser = decode(stream)
    assert len(frames) == 2 and same(frames[0], *s[0]) and same(frames[1], *s[2])
    assert parser.stats.errors["bad packet header"] == parser.stats.corrupt == 1
    assert parser.stats.errors["unmatched 0x02 half"] == 1


def test_complete_fake_header_in_pressure_data_is_the_documented_limit(rng):
    s = [random_sample(rng, sync_in_data=False) for _ in range(3)]
    s[1][0][40:46] = (0xAA, 0x55, 0x03, 0x99, 0x01, 0x02)  # a whole valid header inside packet 0x01
    frames, parser = decode(b"".join(encode_sample(*x) for x in s))
    assert len(frames) == 2 and same(frames[0], *s[0]) and same(frames[1], *s[2])
    assert parser.stats.errors["truncated packet"] == 1


# -- chunk boundaries: hypothesis ------------------------------------------------------------------------
EVENTS = st.lists(st.one_of(
    st.just(("sample",)),
    st.just(("pair",)),  # two gloves interleaved
    st.tuples(st.just("garbage"), st.binary(min_size=1, max_size=60)),
    st.tuples(st.just("fake"), st.binary(max_size=40)),
    st.tuples(st.just("lone"), st.sampled_from([0, 1])),
    st.tuples(st.just("cut"), st.sampled_from([0, 1]), st.integers(6, 120)),
), min_size=1, max_size=14)


def build(events: list[tuple], seed: int) -> tuple[bytes, list[tuple[np.ndarray, np.ndarray, int]]]:
    """A damaged stream and the samples a correct parser must return from it, in order."""
    rng = np.random.default_rng(seed)
    stream, expect = bytearray(), []
    previous: tuple = ()
    for ev in events:
        t, q = random_sample(rng)
        if ev == ("lone", 1) and previous and previous[0] == ("lone", 0):
            # a lone 0x01 right before a lone 0x02 is indistinguishable from one sample (no sequence numbers)
            expect.append((np.concatenate([previous[1][:128], t[128:]]), q, 2))
        if ev[0] == "garbage" and previous and previous[0][0] == "cut":
            continue  # a cut packet topped up by garbage looks whole: the documented limit, not tested here
        previous = (ev, t)
        if ev[0] == "sample":
            stream += encode_sample(t, q)
            expect.append((t, q, 2))
        elif ev[0] == "pair":
            t2, q2 = random_sample(rng)
            a1, a2 = encode_packets(t, q, 2)
            b1, b2 = encode_packets(t2, q2, 3)
            stream += a1 + b1 + a2 + b2
            expect += [(t, q, 2), (t2, q2, 3)]
        elif ev[0] == "garbage":
            stream += ev[1]
        elif ev[0] == "fake":
            stream += SYNC + b"\x01\x02" + ev[1]
        elif ev[0] == "lone":
            stream += encode_packets(t, q)[ev[1]]
        else:
            packets = list(encode_packets(t, q))
            packets[ev[1]] = packets[ev[1]][:-ev[2]]
            stream += b"".join(packets)
    return bytes(stream), expect


@settings(max_examples=150, deadline=None)
@given(events=EVENTS, seed=st.integers(0, 2**16), data=st.data())
def test_any_chunking_gives_the_same_frames_and_counts(events, seed, data):
    stream, expect = build(events, seed)
    whole, p1 = decode(stream)
    assert len(whole) == len(expect)
    assert all(same(f, t, q, st_) for f, (t, q, st_) in zip(whole, expect))
    cuts = data.draw(st.lists(st.integers(1, max(1, len(stream) - 1)), max_size=40, unique=True))
    chunked, p2 = decode(stream, [c for c in cuts if c < len(stream)])
    assert [(f.taxels.tobytes(), f.imu_wxyz.tobytes(), f.sensor_type) for f in chunked] == \
           [(f.taxels.tobytes(), f.imu_wxyz.tobytes(), f.sensor_type) for f in whole]
    assert counters(p2) == counters(p1)


# -- the emulator ---------------------------------------------------------------------------------------
def test_emulator_presses_only_the_real_slots_with_a_few_counts_of_noise():
    emu = JuqiaoEmulator(seed=7)
    taxels = np.stack([emu.sample(k)[0] for k in range(0, 800, 2)])  # two 4 s cycles: pinch and power
    fake = np.setdiff1d(np.arange(256), np.asarray(RIGHT_SLOTS) - 1)
    assert len(RIGHT_SLOTS) == 137 and not taxels[:, fake].any()
    rest = taxels[:25]  # t < 0.5 s: nothing pressed, the bend sensors at their straight-finger offset
    pressure = np.setdiff1d(np.asarray(RIGHT_SLOTS), RIGHT_BEND) - 1
    assert rest[:, pressure].max() <= 3 and rest[:, pressure].max() > 0
    assert (rest[:, np.asarray(RIGHT_BEND) - 1] > 5).all()
    assert taxels.max() > 200 and (taxels == 0xAA).any()
    tips = np.asarray([240, 237, 234, 231, 228]) - 1
    assert taxels[:, tips].max() > 150
    imu = np.stack([emu.sample(k)[1] for k in range(0, 800, 50)])
    assert imu.dtype == np.float32 and np.allclose(np.linalg.norm(imu, axis=1), 1, atol=1e-6)


def test_emulator_is_reproducible_by_seed():
    a, b, c = JuqiaoEmulator(seed=1), JuqiaoEmulator(seed=1), JuqiaoEmulator(seed=2)
    assert all(np.array_equal(a.sample(k)[0], b.sample(k)[0]) for k in (0, 150, 399))
    assert not np.array_equal(a.sample(150)[0], c.sample(150)[0])


def test_emulator_slots_are_the_layout_files_slots():
    def slots(node):
        if isinstance(node, dict):
            for key, value in node.items():
                yield from (value if key == "slots" else slots(value))
        elif isinstance(node, list):
            for item in node:
                yield from slots(item)

    if not LAYOUT.exists():
        pytest.skip("no juqiao_right.toml layout")
    assert set(slots(tomllib.loads(LAYOUT.read_text()))) == set(RIGHT_SLOTS)


def test_emulator_rejects_unknown_options():
    with pytest.raises(SensorError, match="garbage_evry"):
        JuqiaoEmulator(garbage_evry=3)


# -- the driver over a real pseudo-terminal ------------------------------------------------------------
def read_until_done(driver, emulator, limit_s: float = 15.0) -> list:
    """Every frame until the emulator has sent its frames and the driver has read every byte."""
    frames, deadline = [], time.monotonic() + limit_s
    while time.monotonic() < deadline:
        frame = driver.read(timeout=0.2)
        if frame is not None:
            frames.append(frame)
        elif emulator.wait(0):
            return frames
    raise AssertionError("emulator did not finish")


def sample_index(frames: list, emulator: JuqiaoEmulator) -> list[int]:
    """The k of each decoded frame, found by its exact bytes (a KeyError means a frame nobody sent)."""
    sent = {}
    for k in emulator.sent:
        taxels, imu = emulator.sample(k)
        sent[taxels.tobytes() + imu.tobytes()] = k
    return [sent[f.taxels.tobytes() + f.imu_wxyz.astype(np.float32).tobytes()] for f in frames]


def test_driver_decodes_the_emulator_bit_for_bit_through_faults():
    n = 400
    emu = JuqiaoEmulator(rate=0, frames=n, seed=3, garbage_every=9, drop_half_every=13, aa_in_data=True)
    path = emu.start()
    t0 = time.time()
    try:
        with open_driver(f"juqiao:{path}") as glove:
            assert isinstance(glove, JuqiaoDriver)
            frames = read_until_done(glove, emu)
            stats = glove.stats
    finally:
        emu.stop()
    ks = sample_index(frames, emu)
    first = emu.sent.index(ks[0])
    assert ks == emu.sent[first:]  # in order, none missing after the first (opening flushes what came before)
    assert len(ks) > 300
    for frame, k in zip(frames, ks):
        assert same(frame, *emu.sample(k))
        assert math.isnan(frame.t_device) and t0 <= frame.t_host <= time.time()
    after = range(ks[0] + 1, n)
    halves = sum((k + 1) % 13 == 0 for k in after)
    bursts = [k for k in after if (k + 1) % 9 == 0]
    assert halves <= stats.dropped <= halves + 2
    assert len(bursts) <= stats.resyncs <= len(bursts) + 1
    cut_like = sum((k + 1) // 9 % 2 == 1 for k in bursts)
    assert cut_like <= stats.errors.get("truncated packet", 0) <= cut_like + 1
    assert stats.frames == len(frames) and stats.bytes > 284 * len(frames)


def test_device_vanishing_mid_stream_ends_iteration_with_every_frame_intact():
    emu = JuqiaoEmulator(rate=1000, seed=5, aa_in_data=True)
    path = emu.start()
    try:
        with open_driver(f"juqiao:{path}?read_timeout=0.02") as glove:
            frames = [glove.read(timeout=2.0) for _ in range(40)]
            emu.stop()  # closes the master: the device is gone
            started = time.monotonic()
            frames += list(glove)  # must end, not raise
            assert time.monotonic() - started < 2.0
            assert any(key.startswith("device gone") for key in glove.stats.errors)
            with pytest.raises(DeviceGone):
                glove.read(timeout=0.5)
    finally:
        emu.stop()
    ks = sample_index(frames, emu)
    assert len(ks) >= 40 and ks == emu.sent[emu.sent.index(ks[0]):][:len(ks)]


def test_read_times_out_on_a_silent_device_and_options_are_checked():
    emu = JuqiaoEmulator(frames=0)
    path = emu.start()
    try:
        glove = JuqiaoDriver(f"{path}?baud=1000000", read_timeout=0.02)
        assert glove.baud == 1_000_000 and glove.read_timeout == 0.02
        with glove:
            started = time.monotonic()
            assert glove.read(timeout=0.1) is None
            assert 0.09 <= time.monotonic() - started < 1.0
    finally:
        emu.stop()
    with pytest.raises(SensorError, match="valid options: baud, read_timeout"):
        JuqiaoDriver("/dev/null", baudrate=9600)
    with pytest.raises(SensorError, match="not a valid int"):
        JuqiaoDriver("/dev/null?baud=fast")
    with pytest.raises(SensorError, match="cannot open serial port"):
        open_driver("juqiao:/dev/no-such-glove").open()

"""The demonstration file: round trips, crash recovery, truncation, resampling."""

from __future__ import annotations

import json
import logging
import math
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from t2r_toolkit.demo.format import DemoError, DemoWriter
from t2r_toolkit.demo.model import Demo, Stream, best_clock
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import slerp
from t2r_toolkit.types import ChannelsFrame, HandMotionFrame, JointsFrame, ObjectPoseFrame, TaxelFrame

REPO = Path(__file__).resolve().parents[1]


def _hand(i: int, rng: np.random.Generator) -> HandMotionFrame:
    wrist = np.r_[rng.normal(size=3), rng.normal(size=4)]
    wrist[3:] /= np.linalg.norm(wrist[3:])
    return HandMotionFrame(t_device=math.nan, t_host=1000.0 + i / 90, wrist=wrist, keypoints=rng.normal(size=(21, 3)),
                           ergonomics=rng.normal(size=20) if i % 2 else None)


def _write_all_kinds(path: Path, n: int = 50) -> dict[str, list]:
    rng = np.random.default_rng(1)
    written: dict[str, list] = {"hand": [], "taxel": [], "pose": [], "joints": [], "channels": [], "contacts": []}
    meta = {"task": "pick", "object": "mug", "T_world_cam": np.eye(4), "tactile_thresholds": {"fingertip": 12.0}}
    with DemoWriter(path, metadata=meta, attachments={"leap.toml": b"name = 'leap'\n", "cal.npy": b"\x93NUMPY"}) as w:
        for i in range(n):
            h = _hand(i, rng)
            w.write_frame(h)
            written["hand"].append(h)
            tx = TaxelFrame(t_device=5.0 + i / 100, t_host=1000.0 + i / 100 + 0.003,
                            taxels=rng.integers(0, 256, 256, dtype=np.uint8), imu_wxyz=np.array([1.0, 0, 0, 0]))
            w.write_frame(tx)
            written["taxel"].append(tx)
            p = ObjectPoseFrame(t_device=math.nan, t_host=1000.0 + i / 30, pose=np.r_[rng.normal(size=3), 1.0, 0, 0, 0],
                                object_id="mug")
            w.write_frame(p)
            written["pose"].append(p)
            j = JointsFrame(t_device=i * 0.05, t_host=1000.0 + i * 0.05, position=rng.normal(size=16))
            w.write_frame(j)
            written["joints"].append(j)
            c = ChannelsFrame(t_device=math.nan, t_host=1000.0 + i * 0.01, channels=rng.normal(size=8))
            w.write_frame(c)
            written["channels"].append(c)
            contacts = rng.random(8) > 0.5
            w.write("/robot/contacts", contacts, t_host=1000.0 + i * 0.01)
            written["contacts"].append(contacts)
    return written


def test_round_trip_is_bit_for_bit(tmp_path):
    path = tmp_path / "demo.mcap"
    written = _write_all_kinds(path)
    demo = read_demo(path)
    assert demo.complete
    assert set(demo.topics) == {"/human/wrist", "/human/keypoints", "/human/ergonomics", "/human/taxels", "/human/imu",
                                "/object/pose", "/robot/joints", "/robot/tactile", "/robot/contacts"}
    np.testing.assert_array_equal(demo["/human/wrist"].data, [h.wrist for h in written["hand"]])
    np.testing.assert_array_equal(demo["/human/keypoints"].data, [h.keypoints for h in written["hand"]])
    np.testing.assert_array_equal(demo["/human/ergonomics"].data, [h.ergonomics for h in written["hand"] if h.ergonomics is not None])
    np.testing.assert_array_equal(demo["/human/taxels"].data, [f.taxels for f in written["taxel"]])
    assert demo["/human/taxels"].data.dtype == np.uint8
    np.testing.assert_array_equal(demo["/human/taxels"].t_device, [f.t_device for f in written["taxel"]])
    np.testing.assert_array_equal(demo["/human/taxels"].t_host, [f.t_host for f in written["taxel"]])
    np.testing.assert_array_equal(demo["/human/wrist"].t_device, np.full(50, np.nan))
    np.testing.assert_array_equal(demo["/object/pose"].data, [f.pose for f in written["pose"]])
    np.testing.assert_array_equal(demo["/robot/joints"].data, [f.position for f in written["joints"]])
    np.testing.assert_array_equal(demo["/robot/tactile"].data, [f.channels for f in written["channels"]])
    np.testing.assert_array_equal(demo["/robot/contacts"].data, written["contacts"])
    assert demo["/robot/contacts"].data.dtype == np.bool_
    assert demo["/object/pose"].meta["object_id"] == "mug"
    assert demo["/human/wrist"].interp == "se3" and demo["/human/taxels"].interp == "hold"
    assert demo.metadata["task"] == "pick"
    assert demo.metadata["T_world_cam"] == np.eye(4).tolist()
    assert demo.metadata["tactile_thresholds"] == {"fingertip": 12.0}
    assert demo.attachments == {"leap.toml": b"name = 'leap'\n", "cal.npy": b"\x93NUMPY"}


def test_the_file_is_standard_mcap(tmp_path):
    """Any MCAP tool can index it: the summary counts every message and names our encoding."""
    from mcap.reader import make_reader

    path = tmp_path / "demo.mcap"
    _write_all_kinds(path, n=20)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 20 * 8 + 10  # 8 topics a step, ergonomics on odd steps
        assert {c.message_encoding for c in summary.channels.values()} == {"t2r.array/v1"}
        wrist = next(c for c in summary.channels.values() if c.topic == "/human/wrist")
        assert json.loads(wrist.metadata["shape"]) == [7] and wrist.metadata["dtype"] == "<f8"
        # log_time is the host clock in ns, publish_time the device clock (host when the device sends none)
        msgs = [(m.log_time, m.publish_time) for _, ch, m in reader.iter_messages(topics=["/human/taxels"])]
        assert msgs[0] == (int((1000.0 + 0.003) * 1e9), int(5.0 * 1e9))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dtype=st.sampled_from(["<f8", "<f4", "|u1", "<i2", "<u4", "|b1"]),
       shape=st.lists(st.integers(1, 4), min_size=0, max_size=3), n=st.integers(1, 40), seed=st.integers(0, 2**16))
def test_any_array_stream_round_trips(tmp_path, dtype, shape, n, seed):
    rng = np.random.default_rng(seed)
    data = (rng.normal(size=(n, *shape)) * 100).astype(dtype)
    t_host = 100.0 + np.cumsum(rng.random(n))
    t_device = np.where(rng.random(n) < 0.3, np.nan, t_host - 7.0)
    path = tmp_path / f"prop-{seed}.mcap"
    with DemoWriter(path, chunk_bytes=512) as w:
        for i in range(n):
            w.write("/x/custom", data[i], t_device[i], t_host[i])
    s = read_demo(path)["/x/custom"]
    assert s.data.dtype == np.dtype(dtype) and s.data.shape == (n, *shape)
    np.testing.assert_array_equal(s.data, data)
    np.testing.assert_array_equal(s.t_device, t_device)
    np.testing.assert_array_equal(s.t_host, t_host)


def test_write_and_read_speed(tmp_path):
    """5,000 messages of 256 values: write well under 0.5 s, read well under 0.3 s."""
    taxels = np.random.default_rng(0).integers(0, 256, (5000, 256), dtype=np.uint8)
    path = tmp_path / "speed.mcap"
    t = time.perf_counter()
    with DemoWriter(path) as w:
        for i in range(5000):
            w.write("/human/taxels", taxels[i], math.nan, 1000.0 + i * 0.01)
    write_s = time.perf_counter() - t
    t = time.perf_counter()
    demo = read_demo(path)
    read_s = time.perf_counter() - t
    np.testing.assert_array_equal(demo["/human/taxels"].data, taxels)
    assert write_s < 0.5 and read_s < 0.3, (write_s, read_s)


def test_shape_change_and_write_after_close_are_errors(tmp_path):
    w = DemoWriter(tmp_path / "x.mcap")
    w.write("/robot/targets", np.zeros(16), t_host=1.0)
    with pytest.raises(DemoError, match=r"/robot/targets.*\(3,\).*\(16,\)"):
        w.write("/robot/targets", np.zeros(3), t_host=2.0)
    w.close()
    w.close()  # idempotent
    with pytest.raises(DemoError, match="closed"):
        w.write("/robot/targets", np.zeros(16), t_host=3.0)
    assert len(read_demo(tmp_path / "x.mcap")["/robot/targets"]) == 1


def test_two_sources_of_one_kind_get_their_own_topics(tmp_path):
    path = tmp_path / "two.mcap"
    with DemoWriter(path) as w:
        for i in range(3):
            for side, src in ((2, "juqiao:/dev/a"), (1, "juqiao:/dev/b")):
                w.write_frame(TaxelFrame(t_device=math.nan, t_host=float(i), taxels=np.full(256, side, np.uint8),
                                         sensor_type=side), source=src)
    demo = read_demo(path)
    assert (demo["/human/taxels"].data == 2).all() and (demo["/human/taxels/1"].data == 1).all()
    assert demo["/human/taxels/1"].meta["source"] == "juqiao:/dev/b" and demo["/human/taxels/1"].interp == "hold"


def test_not_mcap_is_an_error_naming_the_file(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("hello, this is not a recording\n" * 10)
    with pytest.raises(T2RError, match="notes.mcap.*not an MCAP file"):
        read_demo(bad)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(DemoError, match="empty.mcap"):
        read_demo(empty)
    with pytest.raises(DemoError, match="missing.mcap"):
        read_demo(tmp_path / "missing.mcap")


# -- crashes and truncation -------------------------------------------------------------------------
CHILD = textwrap.dedent("""
    import sys, numpy as np
    from t2r_toolkit.demo.format import DemoWriter
    w = DemoWriter(sys.argv[1], metadata={"task": "crash"}, chunk_seconds=1e9, chunk_bytes=1 << 30)
    i = 0
    while True:
        w.write("/human/taxels", np.full(256, i % 256, np.uint8), float(i), 1000.0 + i * 0.01)
        i += 1
        if i % 40 == 0:
            w.flush()
            print(i, flush=True)
""")


def test_sigkill_mid_write_keeps_every_flushed_chunk(tmp_path, caplog):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True, cwd=REPO)
    flushed = 0
    try:
        while flushed < 400:
            line = proc.stdout.readline()
            assert line, "writer died"
            flushed = int(line)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    with caplog.at_level(logging.WARNING, logger="t2r_toolkit.demo"):
        demo = read_demo(path)
    assert not demo.complete
    s = demo["/human/taxels"]
    assert len(s) >= flushed  # all chunks reported flushed before the kill
    assert len(s) % 40 == 0  # whole chunks only
    np.testing.assert_array_equal(s.t_device, np.arange(len(s), dtype=float))  # a prefix, in order
    np.testing.assert_array_equal(s.data[:, 0], np.arange(len(s)) % 256)
    assert demo.metadata["task"] == "crash"
    assert any("incomplete" in r.message and f"recovered {len(s)} messages" in r.message for r in caplog.records)


def test_truncated_file_reads_up_to_its_last_complete_chunk(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "full.mcap"
    n = 600
    with DemoWriter(path, chunk_seconds=0.5) as w:  # 100 Hz -> 50 messages a chunk
        for i in range(n):
            w.write("/human/taxels", np.full(256, i % 256, np.uint8), math.nan, 1000.0 + i * 0.01)
    data = path.read_bytes()
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 5
    rng = np.random.default_rng(3)
    cuts = list(rng.integers(chunks[0].chunk_start_offset, len(data), 12))
    cuts += [c.chunk_start_offset + c.chunk_length for c in chunks[:3]] + [chunks[2].chunk_start_offset + 1]
    for cut in cuts:
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        demo = read_demo(part)
        done = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        expected = 0 if not done else round((max(c.message_end_time for c in done) / 1e9 - 1000.0) / 0.01) + 1
        got = len(demo["/human/taxels"]) if "/human/taxels" in demo else 0
        assert got == expected, (cut, got, expected)
        if got:
            np.testing.assert_array_equal(demo["/human/taxels"].data[:, 0], np.arange(got) % 256)


def _chunked(path: Path, compression: str, n: int = 100) -> list:
    """``n`` messages at 100 Hz in 10-message chunks; the chunk index of the finished file."""
    from mcap.reader import make_reader

    with DemoWriter(path, chunk_seconds=0.1, compression=compression) as w:
        for i in range(n):
            w.write("/robot/targets", np.full(4, float(i)), math.nan, 10.0 + i * 0.01)
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def _messages_of(chunk) -> np.ndarray:
    first = round((chunk.message_start_time / 1e9 - 10.0) / 0.01)
    return np.arange(first, round((chunk.message_end_time / 1e9 - 10.0) / 0.01) + 1)


# where in a chunk record a byte is flipped: its payload (the end), its CRC, the length of its compression's name,
# the record's opcode and length fields (then where the next record starts is lost too)
FLIPS = {"payload": lambda c: c.chunk_start_offset + c.chunk_length - 5, "crc": lambda c: c.chunk_start_offset + 33,
         "name length": lambda c: c.chunk_start_offset + 38, "opcode": lambda c: c.chunk_start_offset,
         "length": lambda c: c.chunk_start_offset + 2}


@pytest.mark.parametrize("compression", ["none", "zstd"])
@pytest.mark.parametrize("where", list(FLIPS))
def test_a_flipped_byte_in_a_chunk_skips_that_chunk_only(tmp_path, compression, where, caplog):
    """Before: reading stopped at the damaged chunk, the later ones were lost."""
    path = tmp_path / "full.mcap"
    chunks = _chunked(path, compression)
    assert len(chunks) >= 8
    clean = path.read_bytes()
    for k in (1, 4, len(chunks) - 1):  # one in the middle, the last
        data = bytearray(clean)
        data[FLIPS[where](chunks[k])] ^= 0x5A
        path.write_bytes(bytes(data))
        with caplog.at_level(logging.WARNING, logger="t2r_toolkit.demo"):
            demo = read_demo(path)
        expected = np.setdiff1d(np.arange(100), _messages_of(chunks[k]))
        got = demo["/robot/targets"].data[:, 0]
        np.testing.assert_array_equal(got, expected.astype(float), err_msg=f"chunk {k}")
        assert demo.complete and len(demo.damaged) == 1 and demo.lost == len(_messages_of(chunks[k]))
        a, b = demo.damaged[0]
        assert a == chunks[k].chunk_start_offset and b > a
        assert "damaged: skipped 1 stretch(es) of bytes" in caplog.text


def test_a_damaged_chunk_in_a_file_cut_short_is_skipped_too(tmp_path):
    path = tmp_path / "full.mcap"
    chunks = _chunked(path, "zstd")
    data = bytearray(path.read_bytes()[:chunks[6].chunk_start_offset + 40])  # a crash inside the 7th chunk
    data[chunks[2].chunk_start_offset + chunks[2].chunk_length - 5] ^= 0xFF
    path.write_bytes(bytes(data))
    demo = read_demo(path)
    assert not demo.complete and len(demo.damaged) == 1 and demo.lost is None  # no footer: no count to compare
    kept = np.concatenate([_messages_of(c) for i, c in enumerate(chunks[:6]) if i != 2])
    np.testing.assert_array_equal(demo["/robot/targets"].data[:, 0], kept.astype(float))


def _with_channel_metadata(tmp_path: Path, name: str, meta: dict) -> Path:
    """A file whose one channel carries ``meta`` (crafted: the writer never writes such a channel)."""
    from mcap.writer import Writer

    from t2r_toolkit.demo.format import ENCODING, HEADER

    path = tmp_path / name
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="t2r", library="test")
        schema = w.register_schema(name=ENCODING, encoding=ENCODING, data=b"{}")
        cid = w.register_channel(topic="/robot/targets", message_encoding=ENCODING, schema_id=schema, metadata=meta)
        w.add_message(cid, log_time=0, publish_time=0, data=HEADER.pack(math.nan, 1.0) + np.zeros(4).tobytes())
        w.finish()
    return path


@pytest.mark.parametrize(("meta", "message"), [
    ({"shape": "[4]"}, "no 'dtype' in its metadata (keys: shape)"),
    ({"dtype": "O", "shape": "[4]"}, "dtype 'O' cannot be read from raw bytes"),
    ({"dtype": "<f8", "shape": "[4"}, "shape '[4' is not a list of sizes"),
    ({"dtype": "<f8", "shape": "[-4]"}, "shape '[-4]' is not a list of sizes"),
    ({"dtype": "<f8", "shape": "[1e9, 1e9]"}, "shape '[1e9, 1e9]' is not a list of sizes"),
    ({"dtype": "<f8", "shape": "[100000, 100000]"}, "is not a list of sizes"),
    ({"dtype": "float128x", "shape": "[4]"}, "dtype 'float128x' is not a numpy dtype"),
    ({"dtype": "<f8"}, "no 'shape' in its metadata"),
])
def test_crafted_channel_metadata_is_a_one_line_demo_error(tmp_path, meta, message):
    """Before: KeyError / ValueError / TypeError tracebacks from numpy."""
    path = _with_channel_metadata(tmp_path, "crafted.mcap", meta)
    with pytest.raises(DemoError) as err:
        read_demo(path)
    assert str(err.value).startswith(f"{path}: channel '/robot/targets': ") and message in str(err.value)
    assert "\n" not in str(err.value)


def test_the_writer_refuses_arrays_it_could_not_read_back(tmp_path):
    with DemoWriter(tmp_path / "o.mcap") as w, pytest.raises(DemoError, match="dtype object cannot be stored"):
        w.write("/notes", np.array([{"a": 1}], dtype=object), t_host=1.0)


def test_close_from_a_signal_handler_mid_write_finishes_the_file(tmp_path):
    path = tmp_path / "sig.mcap"
    w = DemoWriter(path)
    previous = signal.signal(signal.SIGALRM, lambda *_: w.close())
    signal.setitimer(signal.ITIMER_REAL, 0.05)
    written = 0
    try:
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            try:
                w.write("/human/keypoints", np.full((21, 3), float(written)), math.nan, 1.0 + written * 0.01)
            except DemoError:
                break
            written += 1
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert w.closed and written > 0
    demo = read_demo(path)
    assert demo.complete
    np.testing.assert_array_equal(demo["/human/keypoints"].data[:, 0, 0], np.arange(written))


# -- clocks, rates, gaps ----------------------------------------------------------------------------
def test_best_clock_moves_the_device_clock_onto_the_host_epoch():
    t_device = np.array([5.0, 5.01, 5.02, np.nan])
    t_host = np.array([1000.004, 1000.012, 1000.0235, 1000.04])
    t = best_clock(t_device, t_host)
    # the least-delayed sample (the second: 4.002 - ... ) fixes the offset
    offset = min(1000.004 - 5.0, 1000.012 - 5.01, 1000.0235 - 5.02)
    np.testing.assert_allclose(t[:3], t_device[:3] + offset, rtol=0, atol=1e-12)
    assert t[3] == 1000.04
    np.testing.assert_array_equal(best_clock(np.full(3, np.nan), t_host[:3]), t_host[:3])


def test_rate_and_gaps():
    t = np.r_[np.arange(100) * 0.01, 1.5 + np.arange(50) * 0.01]
    s = Stream("/a", t, t, np.full(len(t), np.nan), np.zeros((len(t), 1)))
    demo = Demo({"/a": s})
    assert demo.rate("/a") == pytest.approx(100.0)
    np.testing.assert_allclose(demo.gaps("/a", 3.0), [[0.99, 1.5]])
    assert demo.duration == pytest.approx(1.99)


# -- resampling -------------------------------------------------------------------------------------
def _demo(**streams: tuple) -> Demo:
    out = {}
    for name, (t, data, interp) in streams.items():
        t = np.asarray(t, float)
        out[name] = Stream(name, t, t, np.full(len(t), np.nan), np.asarray(data), {"interp": interp})
    return Demo(out)


def test_se3_interpolation_matches_a_hand_computed_slerp():
    # 90 deg about z from identity, written with the opposite sign: the short way is still 90 deg
    q1 = -np.array([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    poses = np.array([[0, 0, 0, 1, 0, 0, 0], [1, 2, 3, *q1]], float)
    d = _demo(pose=([0.0, 1.0], poses, "se3")).resample(4.0)
    out = d["pose"].data
    assert out.shape == (5, 7)
    np.testing.assert_allclose(out[2], [0.5, 1.0, 1.5, math.cos(math.pi / 8), 0, 0, math.sin(math.pi / 8)], atol=1e-12)
    # a quarter of the way: 22.5 deg about z -> half-angle 11.25 deg
    np.testing.assert_allclose(out[1, 3:], [math.cos(math.pi / 16), 0, 0, math.sin(math.pi / 16)], atol=1e-12)
    np.testing.assert_allclose(out[1, :3], [0.25, 0.5, 0.75], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(out[:, 3:], axis=1), 1.0)
    assert (out[:, 3] > 0).all()  # sign-continuous: no flip to the written -q1 at the end
    np.testing.assert_allclose(out[4], [1, 2, 3, *(-q1)], atol=1e-12)


def test_slerp_against_the_formula():
    rng = np.random.default_rng(0)
    q0, q1 = rng.normal(size=(2, 4))
    q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    if q0 @ q1 < 0:
        q1 = -q1
    theta = math.acos(q0 @ q1)
    for a in (0.0, 0.3, 0.5, 1.0):
        expected = (math.sin((1 - a) * theta) * q0 + math.sin(a * theta) * q1) / math.sin(theta)
        np.testing.assert_allclose(slerp(q0[None], q1[None], np.array([a]))[0], expected, atol=1e-12)


def test_keypoints_linear_and_taxels_held():
    kp = np.stack([np.zeros((21, 3)), np.ones((21, 3)) * 2.0])
    taxels = np.array([[0] * 256, [10] * 256, [20] * 256], np.uint8)
    d = _demo(kp=([0.0, 2.0], kp, "linear"), tx=([0.0, 1.0, 2.0], taxels, "hold")).resample(4.0)
    np.testing.assert_allclose(d["kp"].data[:, 0, 0], np.arange(9) * 0.25)
    assert d["tx"].data.dtype == np.uint8
    np.testing.assert_array_equal(d["tx"].data[:, 0], [0, 0, 0, 0, 10, 10, 10, 10, 20])
    assert d["tx"].valid.all() and d["kp"].valid.all()
    np.testing.assert_array_equal(d["tx"].t, np.arange(9) * 0.25)


def test_resampling_never_extrapolates():
    a = ([0.0, 1.0, 2.0], np.array([[0.0], [1.0], [2.0]]), "linear")
    b = ([1.0, 2.0, 3.0], np.array([[1], [1], [0]], np.uint8), "hold")
    d = _demo(a=a, b=b)
    common = d.resample(2.0)  # default: the span common to all streams
    np.testing.assert_array_equal(common["a"].t, [1.0, 1.5, 2.0])
    assert common["a"].valid.all() and common["b"].valid.all()
    wide = d.resample(2.0, t0=0.0, t1=3.0)
    np.testing.assert_array_equal(wide["a"].valid, [1, 1, 1, 1, 1, 0, 0])
    assert np.isnan(wide["a"].data[5:]).all() and not np.isnan(wide["a"].data[:5]).any()
    np.testing.assert_array_equal(wide["b"].valid, [0, 0, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(wide["b"].data[:, 0], [0, 0, 1, 1, 1, 1, 0])


def test_resample_a_recorded_file(tmp_path):
    path = tmp_path / "demo.mcap"
    _write_all_kinds(path, n=60)
    d = read_demo(path).resample(20.0)
    lengths = {len(s) for s in d.streams.values()}
    assert len(lengths) == 1 and lengths.pop() > 5
    for s in d.streams.values():
        assert s.valid.all()
        assert not (s.data.dtype.kind == "f" and np.isnan(s.data).any())

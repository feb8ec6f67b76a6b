"""Devices that misbehave: a frame id or device clock that jumps (the driver re-anchors and says so), a message too
large for its stream (ZMQ refuses it, the stream goes on), an emulator asked to listen beyond loopback."""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
import time

import pytest

from t2r_toolkit.sensors.base import ForwardOrder, open_pty
from t2r_toolkit.sensors.lines import TwinTacDriver
from t2r_toolkit.sensors.manus import ManusDriver, ManusEmulator
from t2r_toolkit.sensors.pose import PoseEmulator, PoseStreamDriver, emulated_T_cam_obj
from t2r_toolkit.sensors.zmq_link import DROPPED, MAX_MESSAGE


def _push():
    """A tracker's PUSH socket; `_send` gives up on a message after 50 ms without a reader (while reconnecting)."""
    import zmq

    sock = zmq.Context.instance().socket(zmq.PUSH)
    sock.setsockopt(zmq.SNDTIMEO, 50)
    port = sock.bind_to_random_port("tcp://127.0.0.1")
    return sock, f"tcp://127.0.0.1:{port}"


def _send(sock, message: bytes) -> bool:
    import zmq

    try:
        sock.send(message)
        return True
    except zmq.Again:
        return False


def _pose_message(frame_id: float, t_device: float, k: int = 0) -> bytes:
    T = emulated_T_cam_obj(k)
    return (f"{frame_id!r} {t_device!r} " + " ".join(repr(float(v)) for v in T.ravel())).encode()


def _drain(driver, timeout: float = 1.0) -> list:
    frames = []
    while (f := driver.read(timeout=timeout)) is not None:
        frames.append(f)
    return frames


# -- re-anchoring ------------------------------------------------------------------------------------------
def test_forward_order_drops_strays_and_follows_a_run():
    order = ForwardOrder(anchor=3)
    verdicts = [order.check(v) for v in (1, 2, 2, 1, 3, 1e18, 4, 5, 6, 7, 3, 8)]
    assert verdicts == ["forward", "forward", "duplicate", "behind", "forward", "forward",
                        "behind", "behind", "reanchored", "forward", "behind", "forward"]
    assert order.jumped_from == 1e18 and order.last == 8
    # a run that does not move forward among itself never re-anchors
    order = ForwardOrder(anchor=3)
    assert [order.check(v) for v in (10, 5, 4, 3, 2, 5, 5)] == ["forward"] + ["behind"] * 6


@pytest.mark.parametrize("fault", ["wild id", "tracker restart"])
def test_pose_stream_follows_the_tracker_after_a_frame_id_jump(fault, caplog):
    """150 frames after one frame id of 1e18, or after the tracker restarted its ids and clock: all but the two
    frames that confirm the jump are kept (before: every later frame was dropped as out of order, silently)."""
    push, address = _push()
    try:
        with PoseStreamDriver(address) as drv, caplog.at_level(logging.WARNING):
            for k in range(50):
                push.send(_pose_message(k, 1000.0 + k / 30, k))
            if fault == "wild id":
                push.send(_pose_message(1e18, 1000.0 + 50 / 30, 50))
                later = [(51 + k, 1000.0 + (51 + k) / 30) for k in range(150)]
            else:
                later = [(k, k / 30) for k in range(150)]
            for fid, t in later:
                push.send(_pose_message(fid, t))
            frames = _drain(drv)
    finally:
        push.close(linger=0)
    before = 51 if fault == "wild id" else 50
    assert len(frames) == before + 148
    assert drv.stats.reanchors == 1 and drv.stats.out_of_order == 2
    assert drv.stats.errors["frame id jumped back: re-anchored"] == 1
    assert [f.t_device for f in frames[before:]] == [t for _, t in later[2:]]
    jumped = "1e+18" if fault == "wild id" else "49"
    assert re.search(rf"the frame id jumped back from {re.escape(jumped)} to 5?\d+ .*following it again",
                     caplog.text), caplog.text


def test_a_device_clock_reset_on_a_serial_line_is_followed():
    """TwinTac lines with ``t=`` stamps on a pseudo-terminal; the device restarts its clock mid-stream."""
    master, slave, path = open_pty()
    try:
        with TwinTacDriver(path) as drv:
            line = " ".join(["1000.0"] * 8)
            os.write(master, b"\r\n")  # the first line after opening is discarded as a partial one
            stamps = [k / 100 for k in range(50)] + [k / 100 for k in range(40)]
            for t in stamps:
                os.write(master, f"t={t:.2f} {line}\r\n".encode())
            frames = _drain(drv, timeout=0.5)
    finally:
        os.close(master)
        os.close(slave)
    assert [f.t_device for f in frames] == pytest.approx(stamps[:50] + stamps[52:])
    assert drv.stats.reanchors == 1 and drv.stats.out_of_order == 2


# -- message size -------------------------------------------------------------------------------------------
def test_a_10_mb_pose_message_is_refused_counted_and_the_stream_goes_on():
    """Before: parsed for 4.5 s (262 MB), then counted as malformed. Now ZMQ refuses it unread; the driver counts
    the dropped connection, connects again and reads what the tracker sends next."""
    push, address = _push()
    huge = b"1.0 " * (10 * 1024 * 1024 // 4)
    try:
        with PoseStreamDriver(address) as drv:
            push.send(_pose_message(0, 1.0))
            assert drv.read(timeout=2.0) is not None
            t = time.monotonic()
            push.send(huge)
            frames, k = [], 1
            while len(frames) < 5 and time.monotonic() - t < 5.0:
                k += _send(push, _pose_message(k, 1.0 + k / 30))
                if (f := drv.read(timeout=0.05)) is not None:
                    frames.append(f)
            elapsed = time.monotonic() - t
    finally:
        push.close(linger=0)
    assert len(frames) == 5 and elapsed < 2.0, elapsed
    assert drv.stats.dropped == 1 and drv.stats.errors[DROPPED] == 1
    assert drv.stats.corrupt == 0  # never parsed
    assert frames[0].t_device > 1.0


def test_manus_lines_over_the_cap_are_refused_and_the_glove_goes_on(caplog):
    lines = ManusEmulator()  # not started: only its lines
    push, address = _push()
    try:
        with ManusDriver(address, max_message=MAX_MESSAGE) as drv, caplog.at_level(logging.WARNING):
            push.send(lines.line(0)[1].encode())
            assert drv.read(timeout=2.0) is not None
            push.send(b"0," * 100_000)  # one 200 kB line, as a broken bridge might send
            frames, k, t = [], 1, time.monotonic()
            while len(frames) < 5 and time.monotonic() - t < 5.0:
                k += _send(push, lines.line(k)[1].encode())
                if (f := drv.read(timeout=0.05)) is not None:
                    frames.append(f)
    finally:
        push.close(linger=0)
    assert len(frames) == 5 and drv.stats.dropped == 1 and drv.stats.corrupt == 0
    assert "ZMQ dropped the connection: a message over 65536 bytes" in caplog.text


# -- emulators off loopback ---------------------------------------------------------------------------------
def _emulate(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "t2r_toolkit.cli", "sensors", "emulate", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_emulate_listens_on_the_host_it_is_given():
    """``--host`` was silently ignored (the emulator always listened on 127.0.0.1). 127.0.0.2 is loopback too, so
    this stays on this machine: the pose stream is there and not on 127.0.0.1."""
    proc = _emulate("pose", "--host", "127.0.0.2", "--rate", "100")
    try:
        address = proc.stdout.readline().strip()
        assert re.fullmatch(r"tcp://127\.0\.0\.2:\d+", address), (address, proc.stderr.read())
        port = address.rsplit(":", 1)[1]
        with PoseStreamDriver(address) as drv:
            assert drv.read(timeout=10.0) is not None
        with PoseStreamDriver(f"tcp://127.0.0.1:{port}") as drv:
            assert drv.read(timeout=0.5) is None
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert "warning" not in err  # a loopback address: nothing to warn about


def test_emulate_on_every_interface_warns_and_prints_a_local_address():
    """(It listens on every interface for a moment: ``--frames 0`` ends it at once.)"""
    emu = PoseEmulator(host="0.0.0.0", frames=0)
    try:
        address = emu.start()
        assert emu.endpoint == f"tcp://0.0.0.0:{emu.port}"  # what ZMQ bound
        assert address == f"tcp://127.0.0.1:{emu.port}"
    finally:
        emu.stop()
    proc = _emulate("pose", "--host", "0.0.0.0", "--frames", "0")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert re.fullmatch(r"tcp://127\.0\.0\.1:\d+\n", out)
    assert re.fullmatch(r"warning: the emulator listens on every interface \(port \d+\), not only on this machine: "
                        r"other machines can connect to it\n", err)

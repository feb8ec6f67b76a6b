"""Recording when things go wrong: a device clock in microseconds, a full disk, a folder that cannot be written, the
terminal going away (SIGHUP), the process killed outright (SIGKILL). Real ``t2r collect`` and ``t2r sensors record``
processes, real files (a file-size limit or /dev/full for a full disk), ZMQ on 127.0.0.1."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from t2r_toolkit.collect.recorder import Recorder
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.sensors.manus import ManusEmulator
from t2r_toolkit.sensors.pose import PoseEmulator, emulated_T_cam_obj

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONDONTWRITEBYTECODE": "1"}
FILE_LIMIT = 64 * 1024
"""[bytes] the largest file the "full disk" processes may write (RLIMIT_FSIZE: a write past it fails with EFBIG)."""


def t2r(*args: str, file_limit: int | None = None, unprivileged: bool = False) -> subprocess.Popen:
    """``python -m t2r_toolkit.cli ARGS``; ``file_limit`` [bytes]: no file it writes may grow past it (RLIMIT_FSIZE,
    set by the process itself); ``unprivileged``: without root's right to write anywhere (setpriv drops
    CAP_DAC_OVERRIDE when the tests run as root), so that a folder's permissions apply."""
    cmd = [sys.executable, "-m", "t2r_toolkit.cli", *args]
    if file_limit is not None:
        code = (f"import resource, runpy; resource.setrlimit(resource.RLIMIT_FSIZE, ({file_limit}, {file_limit})); "
                "runpy.run_module('t2r_toolkit.cli', run_name='__main__')")
        cmd[1:3] = ["-c", code]
    if unprivileged and os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: a read-only folder cannot be made without root tricks")
        caps = "-dac_override,-dac_read_search"
        cmd = ["setpriv", f"--inh-caps={caps}", f"--bounding-set={caps}", "--", *cmd]
    return subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finished(proc: subprocess.Popen, timeout: float = 90) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()


def assert_one_error_line(err: str, expected_start: str) -> str:
    """The process said what failed in one ``error:`` line, last, and printed no traceback."""
    assert "Traceback" not in err, err
    last = err.rstrip("\n").splitlines()[-1]
    assert last.startswith(expected_start), err
    return last


@pytest.fixture(scope="module")
def pick(tmp_path_factory) -> Path:
    from test_collect import scripted_pick

    return scripted_pick(tmp_path_factory.mktemp("src") / "pick.mcap", seconds=6.0)


class MicrosecondTracker(PoseEmulator):
    """A tracker that stamps its poses in microseconds since the epoch (as some cameras' SDKs do)."""

    def message(self, k: int) -> bytes:
        T = emulated_T_cam_obj(k, self.rate)
        return (f"{k} {time.time() * 1e6!r} " + " ".join(repr(float(v)) for v in T.ravel())).encode()


# -- clocks that are not in seconds ------------------------------------------------------------------------
def test_record_a_device_clock_in_microseconds_replaced_and_counted(tmp_path):
    """Before: ``struct.error: argument out of range`` in the source thread, 0 messages, rc 0."""
    out = tmp_path / "micro.mcap"
    with MicrosecondTracker() as address:
        proc = t2r("sensors", "record", f"pose:{address}", "--out", str(out), "--duration", "1.5", "--quiet")
        _, err = finished(proc)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    demo = read_demo(out)
    poses = demo["/object/pose"]
    assert demo.complete and len(poses) >= 20
    assert np.isnan(poses.t_device).all() and np.all(np.diff(poses.t_host) > 0)
    assert demo.metadata["timestamps_replaced"] == {"/object/pose": {"t_device": len(poses)}}
    assert f"clocks not in seconds, replaced: /object/pose t_device x{len(poses)}" in err
    assert err.count("is not a time in seconds") == 1  # warned once, counted always


def test_collect_with_a_tracker_in_microseconds_keeps_the_whole_episode(pick, tmp_path):
    """Before: "kept, 12.0 s, 715 ticks", rc 0, but the file held 0.76 s without a footer; the exit hung 30 s."""
    with MicrosecondTracker() as address:
        t = time.monotonic()
        proc = t2r("collect", "--no-viewer", "--quiet", "--source", f"replay:{pick}", "--source", f"pose:{address}",
                   "--duration", "2", "--episodes", "1", "--out", str(tmp_path))
        out, err = finished(proc)
        elapsed = time.monotonic() - t
    assert proc.returncode == 0, err
    assert "episode 1: episode_001.mcap kept, 2.0 s" in out
    demo = read_demo(tmp_path / "episode_001.mcap")
    assert demo.complete and len(demo["/collect/tick"]) >= 60  # 2 s at 60 Hz (2 shared cores: not all)
    assert demo["/collect/tick"].data[-1, 1] >= 1.9
    topic = next(t for t, s in demo.streams.items() if s.meta.get("source") == f"pose:{address}")
    n = len(demo[topic])
    assert demo.metadata["timestamps_replaced"] == {topic: {"t_device": n}} and n > 20
    assert f"clocks not in seconds, replaced: {topic} t_device x{n}" in out
    assert elapsed < 60, elapsed  # startup + 2 s, not a 30 s hang on a dead recorder thread


# -- a full disk ---------------------------------------------------------------------------------------------
def test_collect_on_a_full_disk_fails_in_one_line_and_keeps_nothing(pick, tmp_path):
    """Before: one warning, the episode reported "kept", rc 0, the file cut short without a footer."""
    t = time.monotonic()
    proc = t2r("collect", "--no-viewer", "--quiet", "--source", f"replay:{pick}", "--duration", "5", "--episodes", "1",
               "--out", str(tmp_path), file_limit=FILE_LIMIT)
    out, err = finished(proc)
    elapsed = time.monotonic() - t
    assert proc.returncode == 2, err
    path = tmp_path / "episode_001.mcap"
    last = assert_one_error_line(err, f"error: recording failed: {path}: cannot write: File too large")
    assert "not kept" in last
    assert "episode 1: episode_001.mcap FAILED" in out and f"  not kept: {path}: cannot write: File too large" in out
    assert f"0 episode(s) kept in {tmp_path} (stopped: recording failed)" in err
    demo = read_demo(path)  # what reached the disk is there
    assert not demo.complete and len(demo["/collect/tick"]) > 10
    assert path.stat().st_size <= FILE_LIMIT
    assert elapsed < 60, elapsed


def test_record_on_a_full_disk_fails_in_one_line_and_keeps_what_it_wrote(tmp_path):
    """Before: a traceback from the source thread."""
    out = tmp_path / "full.mcap"
    with ManusEmulator() as address:
        proc = t2r("sensors", "record", f"manus:{address}", "--out", str(out), "--duration", "20", "--quiet",
                   file_limit=FILE_LIMIT)
        _, err = finished(proc)
    assert proc.returncode == 2, err
    assert_one_error_line(err, f"error: recording failed: {out}: cannot write: File too large (")
    demo = read_demo(out)
    assert not demo.complete and len(demo["/human/wrist"]) > 10


# -- folders that cannot be written --------------------------------------------------------------------------
@pytest.fixture
def read_only(tmp_path) -> Path:
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    yield folder
    folder.chmod(0o755)


def test_collect_into_a_folder_it_cannot_write_is_one_line(pick, read_only):
    """Before: "kept" with no file at all (read-only folder), or an OSError traceback (a missing folder in it)."""
    outs = [read_only, read_only / "missing" / "deeper"]
    procs = [t2r("collect", "--no-viewer", "--quiet", "--source", f"replay:{pick}", "--out", str(out), unprivileged=True)
             for out in outs]  # side by side: each spends its time starting
    for out, proc in zip(outs, procs):
        _, err = finished(proc)
        assert proc.returncode == 2, err
        assert err.splitlines()[-1] == f"error: {out}: cannot write episode files there: Permission denied", err
        assert "Traceback" not in err
    assert not list(read_only.iterdir())


def test_record_into_a_folder_it_cannot_write_or_onto_a_full_device_is_one_line(tmp_path, read_only):
    from t2r_toolkit.sensors.pose import write_pose_dir

    folder = write_pose_dir(tmp_path / "poses", frames=3)
    cases = [(read_only / "x.mcap", "Permission denied"), (read_only / "new" / "x.mcap", "No such file or directory"),
             (Path("/dev/full"), "No space left on device")]  # /dev/full: every write fails as on a full disk
    procs = [t2r("sensors", "record", f"pose-dir:{folder}", "--out", str(out), "--quiet", unprivileged=True)
             for out, _ in cases]
    for (out, why), proc in zip(cases, procs):
        _, err = finished(proc)
        assert proc.returncode == 2 and err == f"error: {out}: cannot write: {why}\n", err


# -- signals ---------------------------------------------------------------------------------------------------
def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert path.exists(), proc.communicate(timeout=10)


def test_sighup_with_the_terminal_gone_finalises_the_episode(pick, tmp_path):
    """An SSH session that drops: the terminal goes (every write fails) and SIGHUP arrives. Before: the default
    action, the same loss as SIGKILL."""
    proc = t2r("collect", "--no-viewer", "--source", f"replay:{pick}", "--out", str(tmp_path))
    path = tmp_path / "episode_001.mcap"
    try:
        _wait_for(path, proc)
        time.sleep(1.0)
        proc.stdout.close()  # the terminal is gone: the progress line and the summary cannot be written
        proc.stderr.close()
        proc.send_signal(signal.SIGHUP)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    demo = read_demo(path)
    assert demo.complete and demo.metadata["stopped_by"] == "SIGHUP"
    assert demo.metadata["collect_summary"]["ticks"] == len(demo["/collect/tick"]) > 20


def test_sighup_finalises_a_recording(tmp_path):
    out = tmp_path / "hup.mcap"
    with PoseEmulator() as address:
        proc = t2r("sensors", "record", f"pose:{address}", "--out", str(out))
        try:
            assert "/object/pose" in proc.stderr.readline()  # the first progress line, after ~1 s
            proc.send_signal(signal.SIGHUP)
            _, err = finished(proc)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0, err
    demo = read_demo(out)
    assert demo.complete and demo.metadata["stopped_by"] == "SIGHUP" and len(demo["/object/pose"]) >= 20


def test_a_killed_episode_keeps_its_live_calibration_and_a_summary(tmp_path):
    """SIGKILL: nothing runs at the end. The glove's thresholds, calibrated live on the first 100 frames, and a
    provisional ``collect_summary`` were written when they became known. Before: both were lost."""
    from test_collect import scripted_pick

    pick = scripted_pick(tmp_path / "uncalibrated.mcap", seconds=8.0, thresholds=False)
    proc = t2r("collect", "--no-viewer", "--quiet", "--source", f"replay:{pick}", "--out", str(tmp_path / "out"))
    path = tmp_path / "out" / "episode_001.mcap"
    try:
        _wait_for(path, proc)
        time.sleep(3.5)  # 100 glove frames at 60 Hz take 1.7 s
        proc.kill()
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    demo = read_demo(path)
    assert not demo.complete
    thresholds = demo.metadata["tactile_thresholds"]
    assert set(thresholds) == {"groups", "regions", "baseline"} and len(thresholds["baseline"]) == 256
    summary = demo.metadata["collect_summary"]
    assert summary["partial"] is True and summary["index"] == 1 and summary["ticks"] >= 1
    assert summary["stopped_by"] is None and "stopped_by" not in demo.metadata
    assert demo.metadata["driver_stats"][f"replay:{pick}"]["frames"] > 0  # as of the provisional summary


# -- the recorder thread itself ----------------------------------------------------------------------------------
def test_the_recorder_survives_a_file_that_fails_and_says_why(tmp_path):
    """/dev/full: the episode file's first flush fails. Everything queued for it is counted, nothing hangs."""
    rec = Recorder()
    bad = rec.open(Path("/dev/full"), {"task": "pick"})
    for i in range(5):
        rec.array("/x", np.arange(3.0), 100.0 + i)
    rec.close({"stopped_by": "test"})
    good = rec.open(tmp_path / "next.mcap", {})
    rec.array("/x", np.arange(3.0), 100.0)
    rec.array("/x", np.arange(4.0), 100.1)  # a stream that changes its shape: that record is skipped
    rec.array("/x", np.arange(3.0), 100.2)
    rec.close({})
    t = time.monotonic()
    assert rec.finish(timeout=10.0) and time.monotonic() - t < 5.0
    assert bad.done.is_set() and bad.error == "/dev/full: cannot write: No space left on device" and bad.lost == 5
    assert rec.error == bad.error
    assert good.done.is_set() and good.error is None and good.messages == 2
    assert good.skipped == {"/x: message of shape (4,), the stream holds (3,)": 1}
    assert len(read_demo(tmp_path / "next.mcap")["/x"]) == 2

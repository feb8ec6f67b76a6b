"""``t2r sensors list / probe / emulate`` on the sub-app, against the emulators over real pseudo-terminals."""

from __future__ import annotations

import itertools
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from t2r_toolkit.cli import sensors as cli
from t2r_toolkit.errors import T2RError, UnknownNameError
from t2r_toolkit.plugins import Registry, get_plugins
from t2r_toolkit.sensors.base import Driver, SensorError, open_driver
from t2r_toolkit.sensors.juqiao import JuqiaoEmulator
from t2r_toolkit.types import ChannelsFrame, HandMotionFrame, JointsFrame, ObjectPoseFrame, TaxelFrame

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(cli.app, list(args))


@pytest.fixture
def glove():
    """A right glove streaming at 500 Hz on a pty: (emulator, path)."""
    emu = JuqiaoEmulator(rate=500, seed=9)
    path = emu.start()
    yield emu, path
    emu.stop()


def samples_of(emu: JuqiaoEmulator) -> list[list[int]]:
    return [emu.sample(k)[0].tolist() for k in emu.sent]


def is_run_of(got: list, sent: list) -> bool:
    return any(sent[i:i + len(got)] == got for i in range(len(sent) - len(got) + 1))


# -- list -----------------------------------------------------------------------------------------------
def test_list_shows_every_registered_scheme_with_kind_emulator_and_plugin():
    result = invoke("list")
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert lines[0].split() == ["SCHEME", "KIND", "EMULATOR", "PLUGIN"]
    rows = {line.split()[0]: line.split()[1:] for line in lines[1:]}
    assert set(rows) == set(get_plugins()["sensor_drivers"].names())
    assert rows["juqiao"] == ["glove", "pty", "builtin.sensors"]
    assert rows["twintac"] == ["robot_tactile", "pty", "builtin.sensors"]
    assert rows["fsr"] == ["robot_tactile", "pty", "builtin.sensors"]


def test_list_json():
    result = invoke("list", "--json")
    assert result.exit_code == 0
    entries = {e["scheme"]: e for e in json.loads(result.stdout)}
    assert entries["juqiao"] == {"scheme": "juqiao", "factory": "t2r_toolkit.sensors.juqiao:JuqiaoDriver",
                                 "plugin": "builtin.sensors", "kind": "glove",
                                 "emulator": "t2r_toolkit.sensors.juqiao:JuqiaoEmulator", "transport": "pty",
                                 "error": None}


def test_list_reports_a_driver_that_cannot_be_imported_and_lists_the_rest(monkeypatch):
    registry = Registry("sensor_drivers")
    registry.add("juqiao", "t2r_toolkit.sensors.juqiao:JuqiaoDriver", "builtin.sensors")
    registry.add("ghost", "no_such_module_t2r:Driver", "ghost-plugin")
    monkeypatch.setattr(cli, "get_plugins", lambda: {"sensor_drivers": registry})
    result = invoke("list")
    assert result.exit_code == 0
    assert result.stdout.splitlines()[1].split() == ["ghost", "?", "?", "ghost-plugin"]
    assert "ghost: unavailable: ModuleNotFoundError" in result.stderr


# -- probe ----------------------------------------------------------------------------------------------
def test_probe_json_prints_one_exact_object_per_frame_and_the_report_on_stderr(glove):
    emu, path = glove
    result = invoke("probe", f"juqiao:{path}", "--frames", "20", "--json")
    assert result.exit_code == 0, result.output
    objects = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(objects) == 20 and all(set(o) == {"t", "taxels"} for o in objects)
    assert is_run_of([o["taxels"] for o in objects], samples_of(emu))
    assert all(b["t"] >= a["t"] for a, b in itertools.pairwise(objects))
    assert re.match(rf"juqiao:{path}: 20 frames in \d+\.\d\d s, \d+\.\d frames/s\n"
                    r"dropped 0, corrupt 0, resyncs 0, duplicates 0, out of order 0, re-anchored 0, bytes \d+\n", result.stderr)


def test_probe_reports_rate_and_counters_on_stdout(glove):
    _, path = glove
    result = invoke("probe", f"juqiao:{path}", "--frames", "30")
    assert result.exit_code == 0, result.output
    first, second, *rest = result.stdout.splitlines()
    rate = float(re.fullmatch(rf"juqiao:{path}: 30 frames in \d+\.\d\d s, (\d+\.\d) frames/s", first).group(1))
    assert 100 < rate < 2000  # the emulator streams at 500 Hz
    assert second.startswith("dropped 0, corrupt 0, resyncs 0, duplicates 0, out of order 0, re-anchored 0, bytes ")
    assert all(line.startswith("errors: ") for line in rest)


def test_probe_that_gets_fewer_frames_exits_1_and_says_why():
    emu = JuqiaoEmulator(rate=0, frames=300, seed=1)
    path = emu.start()
    try:
        result = invoke("probe", f"juqiao:{path}", "--frames", "100000", "--timeout", "0.3")
    finally:
        emu.stop()
    assert result.exit_code == 1
    assert result.stdout.splitlines()[-1] == "stopped early: no frame within 0.3 s"


def test_probe_of_a_silent_device_is_an_error():
    emu = JuqiaoEmulator(frames=0)
    path = emu.start()
    try:
        result = invoke("probe", f"juqiao:{path}", "--timeout", "0.1")
    finally:
        emu.stop()
    assert isinstance(result.exception, SensorError)
    assert str(result.exception) == f"juqiao:{path}: no frame received (no frame within 0.1 s)"


@pytest.mark.parametrize(("uri", "error", "message"), [
    ("glove:/dev/ttyACM0", UnknownNameError, "no sensor driver named 'glove'; registered: "),
    ("juqiao", SensorError, "is not a URI; expected SCHEME:TARGET"),
    ("juqiao:/dev/no-such-glove", SensorError, "cannot open serial port '/dev/no-such-glove': No such file"),
    ("twintac:/dev/null?chanels=8", SensorError, "unknown option 'chanels'"),
])
def test_probe_user_mistakes_are_t2r_errors(uri, error, message):
    result = invoke("probe", uri)
    assert isinstance(result.exception, error) and isinstance(result.exception, T2RError)
    assert message in str(result.exception)


# -- frame_to_json --------------------------------------------------------------------------------------
def test_frame_to_json_per_frame_type():
    taxels = np.arange(256, dtype=np.uint8)
    assert cli.frame_to_json(TaxelFrame(math.nan, 2.5, taxels)) == {"t": 2.5, "taxels": list(range(256))}
    hand = HandMotionFrame(1.0, 2.0, wrist=np.arange(7.0), keypoints=np.arange(63.0).reshape(21, 3))
    out = cli.frame_to_json(hand)
    assert out["t"] == 1.0 and out["wrist"] == list(range(7)) and len(out["keypoints"]) == 21
    assert out["keypoints"][20] == [60.0, 61.0, 62.0]
    assert cli.frame_to_json(ObjectPoseFrame(math.nan, 3.0, pose=np.arange(7.0))) == {"t": 3.0, "pose": list(range(7))}
    channels = ChannelsFrame(0.5, 3.0, channels=np.array([1.5, 2.0]))
    assert cli.frame_to_json(channels) == {"t": 0.5, "channels": [1.5, 2.0]}  # the device clock when there is one
    assert cli.frame_to_json(JointsFrame(math.nan, 4.0, position=np.zeros(2))) == {"t": 4.0, "position": [0.0, 0.0]}
    json.dumps(cli.frame_to_json(hand))
    with pytest.raises(TypeError):
        cli.frame_to_json(object())


# -- emulate --------------------------------------------------------------------------------------------
def test_emulate_prints_the_address_and_streams_the_seeded_glove_to_the_end():
    code = "import sys; from t2r_toolkit.cli.sensors import app; app(sys.argv[1:])"
    proc = subprocess.Popen([sys.executable, "-c", code, "emulate", "juqiao", "--pty", "--frames", "120",
                             "--rate", "400", "--seed", "4"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert re.fullmatch(r"/dev/pts/\d+", path), (path, proc.stderr.read() if proc.poll() is not None else "")
        with open_driver(f"juqiao:{path}") as driver:
            frames = list(driver)  # until the emulator exits and the pty vanishes
        assert proc.wait(timeout=10) == 0
    finally:
        proc.kill()
    reference = JuqiaoEmulator(seed=4)
    expected = [reference.sample(k)[0].tolist() for k in range(120)]
    got = [f.taxels.tolist() for f in frames]
    assert len(got) > 60 and got == expected[120 - len(got):]  # every sample after the first one read, to the last


def test_emulate_with_no_frames_prints_exactly_one_line():
    result = invoke("emulate", "fsr", "--frames", "0")
    assert result.exit_code == 0, result.output
    assert re.fullmatch(r"/dev/pts/\d+\n", result.stdout)


class PlainDriver(Driver):
    """A driver without an emulator."""

    scheme, kind = "plain", "glove"

    def _open_device(self) -> None: ...

    def _close_device(self) -> None: ...

    def _read(self, timeout): ...


def test_emulate_a_driver_without_emulator_names_those_with_one(monkeypatch):
    registry = Registry("sensor_drivers")
    registry.add("juqiao", "t2r_toolkit.sensors.juqiao:JuqiaoDriver", "builtin.sensors")
    registry.add("plain", PlainDriver, "test")
    monkeypatch.setattr(cli, "get_plugins", lambda: {"sensor_drivers": registry})
    result = invoke("emulate", "plain", "--frames", "0")
    assert isinstance(result.exception, SensorError)
    assert str(result.exception) == "driver 'plain' has no emulator; drivers with one: juqiao"


@pytest.mark.parametrize(("args", "message"), [
    (["juqiao", "--port", "5555"], "--host/--port apply to network emulators; juqiao's emulator writes to a pseudo-terminal"),
    (["pose-dir", "--host", "0.0.0.0"], "--host/--port apply to network emulators; pose-dir's emulator writes to a folder"),
    (["pose", "--host", "203.0.113.7"], "cannot listen on 203.0.113.7:a free port"),
    (["manus", "--pty"], "manus's emulator serves zmq, not a pty; drop --pty"),
    (["juqiao", "--from", "demo.mcap"], "replaying a recording (source/--from) is not supported yet"),
    (["glove"], "no sensor driver named 'glove'"),
])
def test_emulate_user_mistakes_are_t2r_errors(args, message):
    result = invoke("emulate", *args, "--frames", "0")  # should one not fail, it ends at once
    assert isinstance(result.exception, T2RError), result.output
    assert message in str(result.exception)

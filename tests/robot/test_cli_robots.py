"""``t2r robots list | probe | emulate`` and the replay command's input errors, as a user runs them."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

from conftest import t2r

from t2r_toolkit.robot.base import open_robot


def test_list_shows_the_driver_and_the_hands_with_a_robot():
    result = t2r("robots", "list", only_builtins=True)
    assert result.code == 0, result.err
    assert result.out.splitlines() == [
        "SCHEME     PLUGIN",
        "dynamixel  builtin.robots",
        "",
        "HAND        DRIVER     MOTORS     BAUD  MODE                    CURRENT mA",
        "leap_right  dynamixel      16  4000000  current_based_position         350",
    ]
    plugins = json.loads(t2r("plugins", "--json", only_builtins=True).out)
    robots = next(p for p in plugins if p["name"] == "builtin.robots")
    assert robots["hooks"] == ["t2r_robots"] and robots["registers"] == ["robots:dynamixel"]


def test_probe_reads_every_motor_and_names_a_missing_one(bus):
    result = t2r("robots", "probe", f"dynamixel:{bus.address}", "--hand", "leap")
    assert result.code == 0, result.err
    lines = result.out.splitlines()
    assert lines[0].split() == ["ID", "JOINT", "MODEL", "FW", "MODE", "TORQUE", "TICKS", "ANGLE", "rad", "mA", "V",
                                "°C", "HW", "ERR"]
    assert lines[1].split() == ["0", "0", "1240", "52", "3", "0", "2048", "+0.000", "0", "12.0", "31", "0"]
    assert len(lines) == 18 and lines[-1] == f"16/16 motors answered on dynamixel:{bus.address}"
    assert bus.writes == []  # a probe writes nothing
    bus.set_fault("silent", 14)
    result = t2r("robots", "probe", f"dynamixel:{bus.address}")
    assert result.code == 1
    assert result.err.strip() == (f"dynamixel:{bus.address}: motor(s) 14 did not answer a ping at 4000000 baud "
                                  "(15 of 16 answered; ids from leap_right.toml robot.ids)")


def test_emulate_serves_the_bus_until_sigterm(leap):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [os.getcwd(), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen([sys.executable, "-m", "t2r_toolkit.cli", "robots", "emulate", "leap", "--silent", "3@60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/"), proc.stderr.read() if proc.poll() is not None else port
        robot = open_robot(f"dynamixel:{port}", leap)
        robot.open()  # every motor answers (motor 3 goes silent only after 60 s)
        assert robot.read().position.tolist() == [0.0] * 16
        robot.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=10)
    assert proc.returncode == 0


def _cli(capsys, *args: str) -> tuple[int, str]:
    """The real ``t2r`` entry point, in this process (the error paths need no fresh interpreter)."""
    from t2r_toolkit.cli import main

    capsys.readouterr()
    code = main(list(args))
    return code, capsys.readouterr().err.strip()


def test_bad_inputs_are_one_line_errors(tmp_path, capsys):
    assert _cli(capsys, "robots", "emulate", "leap", "--block", "20:0.5") == (
        2, ("error: --block '20:0.5': expected ID:RAD with ID one of [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, "
            "14, 15], e.g. 5:0.8"))
    assert _cli(capsys, "robots", "emulate", "leap", "--corrupt", "x@1") == (
        2, "error: --corrupt: fault 'x@1': expected ID or ID@SECONDS, e.g. 5 or 5@2.0")
    demo = tmp_path / "missing.mcap"
    assert _cli(capsys, "replay", str(demo), "--robot", "dynamixel:/dev/null") == (
        2, f"error: {demo}: no such demonstration file")
    demo.write_bytes(b"")
    assert _cli(capsys, "replay", str(demo), "--robot", "serial:/dev/null") == (
        2, "error: no robot named 'serial'; registered: dynamixel")
    code, err = _cli(capsys, "robots", "probe", "dynamixel:/nonexistent/tty")
    assert code == 2 and err == ("error: dynamixel:/nonexistent/tty: cannot open serial port '/nonexistent/tty': "
                                 "No such file or directory")

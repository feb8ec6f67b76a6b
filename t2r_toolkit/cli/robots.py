"""``t2r robots list | probe URI | emulate HAND`` and ``t2r replay DEMO --robot URI``: real robot hands."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from t2r_toolkit.cli.output import emit_json, table
from t2r_toolkit.retarget import DEFAULT as DEFAULT_RETARGETER

app = typer.Typer(help="Real robot hands: list, probe, emulate.", no_args_is_help=True)


def mount(root: typer.Typer) -> None:
    """Add ``t2r robots ...`` and ``t2r replay`` to the root app."""
    root.add_typer(app, name="robots")
    root.command("replay")(replay)


# -- list -------------------------------------------------------------------------------------------------
@app.command("list")
def list_robots(as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False) -> None:
    """Registered robot drivers, and the hands whose hand file has a [robot] section."""
    from t2r_toolkit.plugins import get_plugins

    plugins = get_plugins()
    drivers = [{"scheme": e.name, "factory": e.value if isinstance(e.value, str) else repr(e.value),
                "plugin": e.plugin} for e in plugins["robots"]]
    hands = [{"hand": e.name, "driver": e.value.robot.driver, "motors": len(e.value.robot.ids),
              "baud": e.value.robot.baud, "mode": e.value.robot.operating_mode,
              "current_limit_ma": e.value.robot.current_limit_ma, "plugin": e.plugin}
             for e in plugins.hands if e.value.robot is not None]
    if as_json:
        emit_json({"drivers": drivers, "hands": hands})
        return
    typer.echo(table(["SCHEME", "PLUGIN"], [(d["scheme"], d["plugin"]) for d in drivers]))
    typer.echo("")
    typer.echo(table(["HAND", "DRIVER", "MOTORS", "BAUD", "MODE", "CURRENT mA"],
                     [(h["hand"], h["driver"], h["motors"], h["baud"], h["mode"], f"{h['current_limit_ma']:g}")
                      for h in hands], right=(2, 3, 5)) if hands else "(no hand has a [robot] section)")


# -- probe ------------------------------------------------------------------------------------------------
def _cell(value: Any, fmt: str = "{}") -> str:
    return "-" if value is None else fmt.format(value)


@app.command("probe")
def probe(
    uri: Annotated[str, typer.Argument(help="Robot URI, e.g. dynamixel:/dev/ttyUSB0.")],
    hand: Annotated[str, typer.Option("--hand", help="The hand on the bus (its [robot] section names the motors).")]
    = "leap",
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Ping every motor of the hand and read what it reports, writing nothing. Exits 1 when a motor is missing."""
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.robot.base import RobotError, open_robot

    spec = get_plugins().hands.get(hand)
    robot = open_robot(uri, spec)
    missing = None
    try:
        robot.open()
        rows = robot.describe()
    except RobotError as exc:  # a missing motor: still show which ones answer
        if "did not answer a ping" not in str(exc):
            raise
        missing = str(exc)
        rows = []
    finally:
        robot.close()
    if as_json:
        emit_json({"uri": uri, "hand": spec.name, "motors": rows, "error": missing})
    elif rows:
        headers = ["ID", "JOINT", "MODEL", "FW", "MODE", "TORQUE", "TICKS", "ANGLE rad", "mA", "V", "°C", "HW ERR"]
        typer.echo(table(headers,
                         [(r["id"], r["joint"], _cell(r["model"]), _cell(r.get("firmware")), _cell(r.get("mode")),
                           _cell(r.get("torque")), _cell(r.get("position")), _cell(r.get("angle_rad"), "{:+.3f}"),
                           _cell(r.get("current_ma")), _cell(r.get("voltage_v"), "{:.1f}"),
                           _cell(r.get("temperature_c")), _cell(r.get("hardware_error")))
                          for r in rows], right=tuple(range(2, 12))))
    if missing:
        typer.echo(missing, err=True)
        raise typer.Exit(1)
    answered = sum(r["model"] is not None for r in rows)
    if not as_json:
        typer.echo(f"{answered}/{len(rows)} motors answered on {uri}")
    if answered < len(rows):
        raise typer.Exit(1)


# -- emulate ----------------------------------------------------------------------------------------------
def _faults(values: list[str], kind: str) -> dict[int, float]:
    from t2r_toolkit.errors import T2RError
    from t2r_toolkit.robot.emulator import parse_fault

    out = {}
    for text in values:
        try:
            motor, after = parse_fault(text)
        except ValueError as exc:
            raise T2RError(f"--{kind}: {exc}") from None
        out[motor] = after
    return out


@app.command("emulate")
def emulate(
    hand: Annotated[str, typer.Argument(help="The hand whose bus to emulate, e.g. leap.")],
    silent: Annotated[list[str] | None, typer.Option("--silent", help="ID[@S]: motor ID stops answering (S s after "
                                              "start). Repeatable.")] = None,
    corrupt: Annotated[list[str] | None, typer.Option("--corrupt", help="ID[@S]: motor ID's status packets get a "
                                                      "wrong CRC. Repeatable.")] = None,
    overcurrent: Annotated[list[str] | None, typer.Option("--overcurrent", help="ID[@S]: motor ID reports twice its "
                                                   "current limit. Repeatable.")] = None,
    block: Annotated[list[str] | None, typer.Option("--block", help="ID:RAD: an obstacle stops motor ID's joint at RAD "
                                             "(it cannot flex further). Repeatable.")] = None,
    tau: Annotated[float, typer.Option("--tau", min=0.001, help="Motor time constant in seconds (first-order lag).")]
    = 0.05,
    log_file: Annotated[Path | None, typer.Option("--log", help="Append every accepted write as a JSON line.")]
    = None,
) -> None:
    """Emulate the hand's motor bus on a pseudo-terminal; prints the port to open (e.g. /dev/pts/5), one line."""
    from t2r_toolkit.errors import T2RError
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.robot.config import robot_config
    from t2r_toolkit.robot.dynamixel import TickMap
    from t2r_toolkit.robot.emulator import DynamixelBusEmulator
    from t2r_toolkit.robot.signals import Interrupted, stop_on_signals

    spec = get_plugins().hands.get(hand)
    config = robot_config(spec)
    if config.driver != "dynamixel":
        raise T2RError(f"hand {spec.name!r} is driven by {config.driver!r}; the emulator speaks dynamixel only")
    ticks = TickMap.from_config(config)
    obstacles = {}
    for text in block or []:
        ident, _, angle = text.partition(":")
        try:
            motor, rad = int(ident), float(angle)
            k = config.ids.index(motor)
        except ValueError:
            raise T2RError(f"--block {text!r}: expected ID:RAD with ID one of {config.ids}, e.g. 5:0.8") from None
        q = [0.0] * spec.dof
        q[k] = rad
        obstacles[motor] = float(ticks.ticks(q)[k])
    faults = {"silent": _faults(silent or [], "silent"), "corrupt": _faults(corrupt or [], "corrupt"),
              "overcurrent": _faults(overcurrent or [], "overcurrent")}
    try:
        emulator = DynamixelBusEmulator.for_hand(spec, tau_s=tau, faults=faults, block=obstacles, log_path=log_file)
    except ValueError as exc:
        raise T2RError(str(exc)) from None
    with stop_on_signals():
        address = emulator.start()
        try:
            typer.echo(address)
            sys.stdout.flush()
            while True:
                time.sleep(0.5)
        except Interrupted:
            pass
        finally:
            emulator.stop()


# -- replay -----------------------------------------------------------------------------------------------
def _deg(rad: float) -> str:
    return "-" if not math.isfinite(rad) else f"{math.degrees(rad):.2f} deg"


def replay(
    demo: Annotated[Path, typer.Argument(help="The demonstration (.mcap) to play.")],
    robot: Annotated[str, typer.Option("--robot", help="Robot URI, e.g. dynamixel:/dev/ttyUSB0.")],
    hand: Annotated[str, typer.Option("--hand", help="Hand name or alias.")] = "leap",
    retargeter: Annotated[str, typer.Option("--retargeter", help="A registered retargeter (kinematic, "
                                            "kinematic:contact, a plugin's).")] = DEFAULT_RETARGETER,
    speed: Annotated[float, typer.Option("--speed", min=0.01, max=4.0, help="Playback speed (0.5: half speed).")]
    = 1.0,
    start: Annotated[float, typer.Option("--start", min=0.0, help="Skip this many seconds of the demonstration.")]
    = 0.0,
    duration: Annotated[float | None, typer.Option("--duration", min=0.0, help="Play at most this many seconds.")]
    = None,
    tactile: Annotated[list[str] | None, typer.Option("--tactile", help="A robot tactile source to record, e.g. "
                                               "twintac:/dev/ttyUSB1 or fsr:/dev/ttyACM0. Repeatable.")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="The recording (default: DEMO.replay.mcap beside it).")]
    = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Read the present pose, write nothing to the bus: "
                                          "print every goal instead.")] = False,
) -> None:
    """Play a demonstration's retargeted trajectory on the real hand and record its joint states and touch."""
    from t2r_toolkit.demo.format import DemoWriter
    from t2r_toolkit.demo.reader import read_demo
    from t2r_toolkit.errors import T2RError
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.robot.base import open_robot
    from t2r_toolkit.robot.controller import HandController
    from t2r_toolkit.robot.dryrun import DryRunRobot
    from t2r_toolkit.robot.recording import DemoClock, ReplayRecording, TactileReaders, replay_path
    from t2r_toolkit.robot.replay import plan_replay, play
    from t2r_toolkit.robot.signals import Interrupted, stop_on_signals

    if not demo.is_file():
        raise T2RError(f"{demo}: no such demonstration file")
    spec = get_plugins().hands.get(hand)
    target = open_robot(robot, spec)  # checks the URI and the hand's [robot] section before the slow part
    recording_path = out or replay_path(demo)
    if recording_path.resolve() == demo.resolve():
        raise T2RError(f"--out {out}: would overwrite the demonstration")
    raw = read_demo(demo)
    print(f"retargeting {demo.name} onto {spec.name} ({retargeter}) ...", file=sys.stderr, flush=True)
    plan = plan_replay(raw, spec, retargeter, start_s=start, duration_s=duration)
    typer.echo(f"plan: {len(plan.t)} targets over {plan.duration:.2f} s of {demo.name} ({retargeter}), "
               f"played at speed {speed:g}")
    if dry_run:
        target = DryRunRobot(target, typer.echo)
    clock = DemoClock(float(plan.t[0]), speed)
    metadata = {**raw.metadata, "hand": spec.name, "retargeter": retargeter,
                "replay": {"of": demo.name, "robot": robot, "speed": speed, "start_s": start,
                           "duration_s": plan.duration, "t_first": float(plan.t[0]),
                           "clock": "t = t_first + speed * (wall - wall_start)"}}
    writer = None if dry_run else DemoWriter(recording_path, metadata=metadata,
                                            attachments={spec.file.name: spec.file.read_bytes()})
    recording = ReplayRecording(writer, clock, robot) if writer is not None else None
    bus_s: list[float] = []
    controller = HandController.for_robot(target, on_cycle=recording.on_cycle if recording else
                                          (lambda c: bus_s.append(c.bus_s)))
    readers = None
    interrupted: Interrupted | None = None
    result = None
    try:
        with stop_on_signals():
            try:
                with controller:
                    cfg = spec.robot
                    state = "dry run: torque stays off" if dry_run else "torque on"
                    typer.echo(f"{spec.name} on {robot}: {spec.dof} motors answered, {state} "
                               f"({cfg.operating_mode}, current limit {cfg.current_limit_ma:g} mA, "
                               f"control {cfg.safety.control_hz:g} Hz)")
                    if tactile and not dry_run:
                        readers = TactileReaders(tactile, recording.on_tactile)
                    result = play(plan, controller, speed=speed, clock=clock)
            except Interrupted as exc:
                interrupted = exc
    finally:
        if readers is not None:
            readers.close()
        if writer is not None:
            summary = {"cycles": controller.cycles, "bus_errors": controller.bus_errors,
                       "fault": controller.fault, "interrupted": interrupted.name if interrupted else None,
                       "torque_off_confirmed": controller.confirmed_off}
            writer.add_metadata({"replay_result": summary})
            writer.close()
    if recording is not None:
        bus_s = recording.bus_s
    off = f"torque off ({controller.confirmed_off}/{spec.dof} motors confirmed)"
    if dry_run:
        off = f"dry run: nothing was written to the bus ({target.writes} goals printed)"
    if interrupted is not None:
        typer.echo(f"{interrupted}: {off}" + (f"; partial recording {recording_path}" if writer else ""), err=True)
        raise typer.Exit(interrupted.exit_code)
    _report(plan, result, recording, bus_s, controller, off, recording_path if writer else None)


def _report(plan, result, recording, bus_s, controller, off, path) -> None:
    import numpy as np

    from t2r_toolkit.robot.replay import tracking_error

    typer.echo(f"approach: {result.approach_s:.2f} s from the present pose; played {plan.duration:.2f} s in "
               f"{result.played_s:.2f} s, {controller.cycles} bus cycles ({controller.bus_errors} failed, velocity "
               f"clamp active in {controller.clamped_cycles})")
    if bus_s:
        ms = 1e3 * np.asarray(bus_s)
        typer.echo(f"bus time per cycle (read + write): median {np.median(ms):.2f} ms, "
                   f"p95 {np.percentile(ms, 95):.2f} ms")
    if recording is not None:
        tr = tracking_error(plan, recording.cycles)
        typer.echo(f"tracking error (measured - planned, {tr.cycles} cycles): median {_deg(tr.median)}, "
                   f"p95 {_deg(tr.p95)}, max {_deg(tr.max)}")
    typer.echo(off)
    if path is not None:
        from t2r_toolkit.demo.reader import read_demo

        counts = {t: len(s) for t, s in read_demo(path).streams.items()}
        typer.echo(f"recorded {path}: " + ", ".join(f"{t} {n}" for t, n in counts.items()))

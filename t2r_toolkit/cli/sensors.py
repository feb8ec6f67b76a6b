"""``t2r sensors``: list the registered drivers, probe a source, run a device emulator, record sources."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from t2r_toolkit.cli.output import emit_json, table
from t2r_toolkit.cli.record import record
from t2r_toolkit.jsonio import dumps
from t2r_toolkit.plugins import get_plugins

if TYPE_CHECKING:
    from t2r_toolkit.types import DriverStats

app = typer.Typer(help="Sensor drivers: list, probe, emulate, record.", no_args_is_help=True)
app.command("record")(record)

LOCAL_HOST = "127.0.0.1"
"""Where emulators listen unless --host says otherwise (`t2r_toolkit.sensors.base.LOOPBACK`)."""


# -- frames as JSON ---------------------------------------------------------------------------------
def frame_to_json(frame: object) -> dict[str, Any]:
    """One frame as a JSON-able dict: ``{"t": seconds, ...}`` with the frame type's payload."""
    from t2r_toolkit.types import ChannelsFrame, HandMotionFrame, JointsFrame, ObjectPoseFrame, TaxelFrame

    if isinstance(frame, TaxelFrame):
        return {"t": float(frame.t), "taxels": frame.taxels.tolist()}
    if isinstance(frame, HandMotionFrame):
        return {"t": float(frame.t), "wrist": frame.wrist.tolist(), "keypoints": frame.keypoints.tolist()}
    if isinstance(frame, ObjectPoseFrame):
        return {"t": float(frame.t), "pose": frame.pose.tolist()}
    if isinstance(frame, ChannelsFrame):
        return {"t": float(frame.t), "channels": frame.channels.tolist()}
    if isinstance(frame, JointsFrame):
        out: dict[str, Any] = {"t": float(frame.t), "position": frame.position.tolist()}
        for name in ("velocity", "effort"):
            value = getattr(frame, name)
            if value is not None:
                out[name] = value.tolist()
        return out
    raise TypeError(f"no JSON form for {type(frame).__name__}")


# -- list -------------------------------------------------------------------------------------------
def _describe(factory: Any) -> dict[str, Any]:
    """kind / emulator transport of a registered factory, or why it cannot be imported."""
    from t2r_toolkit.sensors.base import resolve

    try:
        cls = resolve(factory)
        emulator = getattr(cls, "emulator", None)
        transport = getattr(resolve(emulator), "transport", "?") if emulator else None
    except (ImportError, AttributeError) as exc:  # one broken driver must not hide the others
        return {"kind": None, "emulator": None, "transport": None, "error": f"{type(exc).__name__}: {exc}"}
    return {"kind": getattr(cls, "kind", None), "emulator": emulator, "transport": transport, "error": None}


@app.command("list")
def list_drivers(as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False) -> None:
    """Every registered driver scheme: what it measures, its emulator, the plugin that provides it."""
    entries = [(e, _describe(e.value)) for e in get_plugins()["sensor_drivers"]]
    if as_json:
        emit_json([{"scheme": e.name, "factory": e.value if isinstance(e.value, str) else repr(e.value),
                    "plugin": e.plugin, **d} for e, d in entries])
        return
    rows = [(e.name, d["kind"] or "?", d["transport"] or ("?" if d["error"] else "-"), e.plugin) for e, d in entries]
    typer.echo(table(["SCHEME", "KIND", "EMULATOR", "PLUGIN"], rows))
    for e, d in entries:
        if d["error"]:
            typer.echo(f"{e.name}: unavailable: {d['error']}", err=True)


# -- probe ------------------------------------------------------------------------------------------
def summary(uri: str, frames: int, span_s: float, stats: DriverStats, stopped: str | None) -> str:
    """The probe's closing report: frame count and rate, the counters, the error reasons."""
    rate = f"{(frames - 1) / span_s:.1f} frames/s" if frames > 1 and span_s > 0 else "rate n/a"
    counters = (f"dropped {stats.dropped}, corrupt {stats.corrupt}, resyncs {stats.resyncs}, "
                f"duplicates {stats.duplicates}, out of order {stats.out_of_order}, re-anchored {stats.reanchors}, "
                f"bytes {stats.bytes}")
    lines = [f"{uri}: {frames} frames in {span_s:.2f} s, {rate}", counters]
    if stats.errors:
        lines.append("errors: " + ", ".join(f"{reason} {n}" for reason, n in sorted(stats.errors.items())))
    if stopped:
        lines.append(f"stopped early: {stopped}")
    return "\n".join(lines)


@app.command("probe")
def probe(
    uri: Annotated[str, typer.Argument(help="Source URI, SCHEME:TARGET[?KEY=VALUE&...], e.g. juqiao:/dev/ttyACM0.")],
    frames: Annotated[int, typer.Option("--frames", "-n", min=1, help="Frames to read.")] = 100,
    timeout: Annotated[float, typer.Option("--timeout", min=0.0, help="Seconds to wait for each frame.")] = 5.0,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object per frame on stdout, the report on stderr.")]
    = False,
) -> None:
    """Open a source, read frames, report the rate and what the driver counted.

    Exits 1 when fewer frames than asked arrived (timeout, device gone); a source that sends
    nothing at all is an error (exit 2).
    """
    from t2r_toolkit.cli.record import split_options  # the same URI?KEY=VALUE options as `t2r sensors record`
    from t2r_toolkit.sensors.base import DeviceGone, SensorError, open_driver

    base, options = split_options(uri)
    driver = _loaded(lambda u: open_driver(u, **options), base)
    got, first, last, stopped = 0, 0.0, 0.0, None
    with driver:
        while got < frames:
            try:
                frame = driver.read(timeout=timeout)
            except DeviceGone as exc:
                stopped = f"device gone: {exc}"
                break
            except StopIteration:
                stopped = "end of source"
                break
            if frame is None:
                stopped = f"no frame within {timeout:g} s"
                break
            last = time.monotonic()
            first = first if got else last
            got += 1
            if as_json:
                sys.stdout.write(dumps(frame_to_json(frame)) + "\n")
                sys.stdout.flush()
    typer.echo(summary(driver.uri, got, last - first, driver.stats, stopped), err=as_json)
    if got == 0:
        raise SensorError(f"{uri}: no frame received ({stopped})")
    if got < frames:
        raise typer.Exit(1)


# -- emulate ----------------------------------------------------------------------------------------
def emulator_class(name: str) -> type:
    """The emulator class of the driver registered as ``name`` (a `SensorError` if it has none)."""
    from t2r_toolkit.sensors.base import SensorError, resolve

    registry = get_plugins()["sensor_drivers"]
    driver = _loaded(resolve, registry.get(name))
    if not getattr(driver, "emulator", None):
        with_one = [e.name for e in registry if _describe(e.value)["emulator"]]
        raise SensorError(f"driver {name!r} has no emulator; drivers with one: {', '.join(with_one) or '(none)'}")
    return _loaded(resolve, driver.emulator)


def _loopback(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only (127.0.0.0/8, ::1, localhost)."""
    import ipaddress

    try:
        return host == "localhost" or ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:  # a host name: it may resolve to any interface
        return False


def _loaded(load: Any, what: Any) -> Any:
    """``load(what)``, with a driver module that cannot be imported reported as one `SensorError` line."""
    from t2r_toolkit.sensors.base import SensorError

    try:
        return load(what)
    except ImportError as exc:
        raise SensorError(f"cannot load the driver for {what!r}: {type(exc).__name__}: {exc}") from None


@app.command("emulate")
def emulate(
    name: Annotated[str, typer.Argument(help="Driver scheme whose device to emulate, e.g. juqiao.")],
    pty: Annotated[bool, typer.Option("--pty", help="Serve on a pseudo-terminal (serial devices).")] = False,
    rate: Annotated[float | None, typer.Option("--rate", min=0.0, help="Samples/s (default: device's; 0: as read).")]
    = None,
    frames: Annotated[int | None, typer.Option("--frames", min=0, help="Stop after N samples (default: Ctrl-C).")]
    = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the emulated data.")] = 0,
    source: Annotated[Path | None, typer.Option("--from", help="Replay this recording (where supported).")] = None,
    host: Annotated[str, typer.Option("--host", help="Address to bind (network emulators).")] = LOCAL_HOST,
    port: Annotated[int | None, typer.Option("--port", help="Port to bind (network emulators; default: free).")] = None,
) -> None:
    """Stream what the device would send; prints the address a driver opens (e.g. /dev/pts/5), one line."""
    from t2r_toolkit.sensors.base import SensorError

    cls = emulator_class(name)
    transport = getattr(cls, "transport", "?")
    options: dict[str, Any] = {}
    if pty and transport != "pty":
        raise SensorError(f"{name}'s emulator serves {transport}, not a pty; drop --pty")
    if transport != "zmq":
        if port is not None or host != LOCAL_HOST:
            where = {"pty": "a pseudo-terminal", "dir": "a folder"}.get(transport, transport)
            raise SensorError(f"--host/--port apply to network emulators; {name}'s emulator writes to {where}")
    else:
        if port is not None:
            options["port"] = port
        if host != LOCAL_HOST:
            options["host"] = host
    emulator = cls(rate=rate, source=None if source is None else str(source), seed=seed, frames=frames, **options)
    address = emulator.start()
    if not _loopback(host):
        where = "every interface" if host in ("0.0.0.0", "::", "*") else host
        typer.echo(f"warning: the emulator listens on {where} (port {getattr(emulator, 'port', '?')}), not only on "
                   "this machine: other machines can connect to it", err=True)
    try:
        typer.echo(address)
        sys.stdout.flush()
        wait = getattr(emulator, "wait", None)  # `wait(timeout) -> bool`: True once a frames=N emulator is done
        if wait is None:
            while True:
                time.sleep(0.5)
        while not wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()

"""``t2r sensors record URI... --out FILE.mcap``: record every source into one demonstration file.

Each source runs in its own thread (``driver.read`` -> `DemoWriter.write_frame`); the main thread
shows progress on stderr and stops on ``--duration``, Ctrl-C/SIGTERM/SIGHUP (a second signal closes
the file at once) or when every source has ended. A device that disappears ends its thread with a
warning and the recording goes on. The file is always finalised; the driver statistics go into
its metadata (``driver_stats``). Driver options ride on the URI: ``pose-dir:ob_in_cam?rate=15``.
A file that cannot be written (folder, disk full) ends the recording with one error line and exit 2;
the file keeps what reached the disk.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from t2r_toolkit.cli.output import HANGUP_SIGNALS, say

if TYPE_CHECKING:  # imported when the command runs: listing the commands stays cheap
    from t2r_toolkit.demo.format import DemoWriter
    from t2r_toolkit.sensors.base import Driver

log = logging.getLogger(__name__)

PROGRESS_INTERVAL = 1.0
"""Seconds between progress lines on stderr."""
JOIN_TIMEOUT = 3.0
"""How long to wait for a source thread to notice the stop [s] (reads time out every 0.2 s)."""


def split_options(uri: str) -> tuple[str, dict[str, Any]]:
    """``"pose-dir:/d?rate=15&follow=true"`` -> ``("pose-dir:/d", {"rate": 15, "follow": True})``."""
    from t2r_toolkit.sensors.base import parse_uri, split_query

    scheme, target = parse_uri(uri)
    target, options = split_query(target)
    return f"{scheme}:{target}", options


def _key_values(items: list[str]) -> dict[str, Any]:
    from t2r_toolkit.sensors.base import SensorError

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SensorError(f"--meta {item!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def _named_or_attached(value: str | None, attachments: dict[str, bytes]) -> str | None:
    """A hand/layout given as a file is attached under its file name; a name is kept as is."""
    if value is None:
        return None
    path = Path(value)
    if path.is_file():
        attachments[path.name] = path.read_bytes()
        return path.name
    return value


def _pump(driver: Driver, uri: str, writer: DemoWriter, stop: threading.Event) -> None:
    """One source's thread: read frames into the writer until stop, end of source or device gone."""
    from t2r_toolkit.demo.format import DemoError
    from t2r_toolkit.sensors.base import DeviceGone

    try:
        while not stop.is_set():
            try:
                frame = driver.read(timeout=0.2)
            except StopIteration:
                log.info("%s: source ended", uri)
                return
            except DeviceGone as exc:
                driver.stats.count(f"device gone: {exc}")
                log.warning("%s: device gone (%s); the recording goes on without it", uri, exc)
                return
            except Exception as exc:  # noqa: BLE001 - a driver bug must not lose the other sources' data
                driver.stats.count(f"driver error: {type(exc).__name__}: {exc}")
                log.warning("%s: driver failed (%s: %s); the recording goes on without it", uri, type(exc).__name__, exc)
                return
            if frame is not None:
                try:
                    writer.write_frame(frame, source=uri)
                except DemoError as exc:
                    if writer.error is None and not writer.closed:  # this frame only (a stream changed shape)
                        driver.stats.count(f"not recorded: {exc}", "dropped")
                        continue
                    stop.set()  # the file failed (disk full, ...), or a second signal closed it
                    return
    finally:
        try:
            driver.close()
        except Exception as exc:  # noqa: BLE001 - closing must not stop the recording's finalisation
            log.warning("%s: close failed: %s", uri, exc)


def record(
    uris: Annotated[list[str], typer.Argument(help="Sources, e.g. manus:tcp://127.0.0.1:8000 pose-dir:run/ob_in_cam?rate=30")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The demonstration file to write (.mcap).")],
    duration: Annotated[float | None, typer.Option("--duration", "-d", help="Stop after this many seconds.")] = None,
    task: Annotated[str | None, typer.Option(help="Task name, stored in the metadata.")] = None,
    object_name: Annotated[str | None, typer.Option("--object", help="Object name.")] = None,
    hand: Annotated[str | None, typer.Option(help="Hand name, or a hand file to attach.")] = None,
    layout: Annotated[str | None, typer.Option(help="Tactile layout name, or a layout file to attach.")] = None,
    operator: Annotated[str | None, typer.Option(help="Who demonstrates.")] = None,
    meta: Annotated[list[str] | None, typer.Option("--meta", help="KEY=VALUE metadata (VALUE as JSON if it parses).")] = None,
    attach: Annotated[list[Path] | None, typer.Option("--attach", help="A file to attach (calibration, spec).")] = None,
    chunk_seconds: Annotated[float, typer.Option(help="Chunk length in seconds: a crash loses at most this much.")] = 0.25,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress on stderr.")] = False,
) -> None:
    """Record sources into one MCAP demonstration until --duration, Ctrl-C/SIGTERM or the sources end."""
    from t2r_toolkit.demo.format import DemoError, DemoWriter
    from t2r_toolkit.sensors.base import SensorError, open_driver

    attachments: dict[str, bytes] = {}
    for path in attach or []:
        if not path.is_file():
            raise SensorError(f"--attach {str(path)!r}: no such file")
        attachments[path.name] = path.read_bytes()
    metadata: dict[str, Any] = {k: v for k, v in {
        "task": task, "object": object_name, "operator": operator,
        "hand": _named_or_attached(hand, attachments), "layout": _named_or_attached(layout, attachments),
    }.items() if v is not None}
    metadata.update(_key_values(meta or []))

    drivers: list[tuple[str, Driver]] = []
    try:
        for uri in uris:
            base, options = split_options(uri)
            drivers.append((base, open_driver(base, **options).open()))
    except BaseException:
        for _, d in drivers:
            d.close()
        raise
    metadata["sources"] = {uri: {"kind": d.kind, "options": {k: str(v) for k, v in d.options.items()}}
                           for uri, d in drivers}
    metadata["recorded_at"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")

    try:
        writer = DemoWriter(out, metadata=metadata, attachments=attachments, chunk_seconds=chunk_seconds)
    except BaseException:
        for _, d in drivers:
            d.close()
        raise
    stop = threading.Event()
    reason = ["sources ended"]

    def on_signal(signum: int, _frame: Any) -> None:
        if stop.is_set():  # second signal: finish the file now; threads see a closed writer
            writer.close()
            raise SystemExit(128 + signum)
        reason[0] = signal.Signals(signum).name
        stop.set()

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for name in HANGUP_SIGNALS:
            sig = getattr(signal, name)
            previous[sig] = signal.signal(sig, on_signal)
    threads = [threading.Thread(target=_pump, args=(d, uri, writer, stop), name=f"record {uri}", daemon=True)
               for uri, d in drivers]
    start = time.monotonic()
    try:
        for t in threads:
            t.start()
        next_progress = start + PROGRESS_INTERVAL
        while not stop.wait(0.05):
            now = time.monotonic()
            if duration is not None and now - start >= duration:
                reason[0] = "duration"
                break
            if not any(t.is_alive() for t in threads):
                break
            try:
                writer.poll()
            except DemoError:
                break  # the file failed: reported below
            if not quiet and now >= next_progress:
                _progress(now - start, writer)
                next_progress += PROGRESS_INTERVAL
    finally:
        stop.set()
        for t in threads:
            t.join(JOIN_TIMEOUT)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        try:
            if not writer.closed:
                writer.add_metadata({"driver_stats": {uri: d.stats.as_dict() for uri, d in drivers},
                                     "stopped_by": reason[0], "recorded_s": round(time.monotonic() - start, 3)})
            writer.close()
        except DemoError:
            pass  # writer.error says why: reported below
    counts = writer.counts
    if not quiet:
        _progress(time.monotonic() - start, writer)
    if writer.error is not None:
        raise DemoError(f"recording failed: {writer.error} ({sum(counts.values())} messages recorded; the file keeps "
                        "those that reached the disk, read_demo recovers them)")
    replaced = "; clocks not in seconds, replaced: " + ", ".join(
        f"{topic} {clock} x{n}" for topic, clocks in writer.replaced.items() for clock, n in clocks.items())
    say(f"{out}: {sum(counts.values())} messages in {len(counts)} streams ({reason[0]})"
        + (replaced if writer.replaced else ""), err=True)


def _progress(elapsed: float, writer: DemoWriter) -> None:
    counts = "  ".join(f"{topic} {n}" for topic, n in writer.counts.items()) or "(no frames yet)"
    end = "\r" if sys.stderr.isatty() else "\n"
    say(f"{elapsed:6.1f} s  {counts}", err=True, end=end)

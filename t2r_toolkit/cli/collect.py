"""``t2r collect``: demonstrate while seeing, live, how the target hand(s) would touch the object.

Runs `t2r_toolkit.collect.Collector`: the sources (default: the synthetic demonstrator) are retargeted to every
``--hand``, each hand is simulated with the tracked object, and the viewer (http://127.0.0.1:PORT) shows the
region contacts against the human's touch. Episodes are one MCAP each in ``--out``. Ctrl-C or SIGTERM finalises
the open episode (a second signal closes its file at once); a summary per episode is printed at the end.
"""

from __future__ import annotations

import json
import logging
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from t2r_toolkit.collect import DEFAULT_RATE_HZ, DEFAULT_SOURCE, CollectOptions, Collector

PROGRESS_INTERVAL = 1.0
"""Seconds between progress lines on stderr."""


def collect(
    hand: Annotated[list[str] | None, typer.Option("--hand", help="Target hand (repeat for several side by side).")] = None,
    source: Annotated[list[str] | None, typer.Option(
        "--source", help=f"Sensor driver URI (repeat to fuse several); default {DEFAULT_SOURCE}.")] = None,
    retargeter: Annotated[str, typer.Option(help="Registered retargeter: kinematic (the hand motion alone) or "
                                                 "kinematic:contact (object-aware: fingertips the human holds on the "
                                                 "tracked object are put on it).")] = "kinematic",
    task: Annotated[str | None, typer.Option(help="Task scene; default: the one the sources name.")] = None,
    object_name: Annotated[str | None, typer.Option("--object", help="Object of the task.")] = None,
    seed: Annotated[int | None, typer.Option(help="Scene seed; default: the sources' seed, else 0.")] = None,
    layout: Annotated[str | None, typer.Option(help="Glove tactile layout (name or .toml).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the episode files.")] = Path("demos"),
    episodes: Annotated[int | None, typer.Option(help="Stop after this many kept episodes.")] = None,
    duration: Annotated[float | None, typer.Option(
        "--duration", "-d", help="Length of each episode [s]; episodes then start and stop by themselves.")] = None,
    rate: Annotated[float, typer.Option("--rate", help="Loop rate [Hz].")] = DEFAULT_RATE_HZ,
    no_viewer: Annotated[bool, typer.Option("--no-viewer", help="Run headless (episodes start at once).")] = False,
    host: Annotated[str, typer.Option(help="Viewer address; loopback unless you mean to share it.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Viewer port (0: a free one).")] = 8080,
    json_out: Annotated[bool, typer.Option("--json", help="Print the episode summaries as JSON on stdout.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress on stderr.")] = False,
    robot: Annotated[str | None, typer.Option("--robot", help="Mirror the first hand on this real robot, e.g. "
                                              "dynamixel:/dev/ttyUSB0 (docs/real-robot.md).")] = None,
) -> None:
    """Collect demonstrations with live robot-touch feedback (Ctrl-C finishes the open episode)."""
    auto = no_viewer or duration is not None
    options = CollectOptions(hands=tuple(hand or ("leap",)), sources=tuple(source or (DEFAULT_SOURCE,)),
                             retargeter=retargeter, task=task, object=object_name, seed=seed, layout=layout, out=out,
                             episodes=episodes if episodes is not None else (1 if no_viewer else None),
                             duration=duration, auto_start=auto, rate_hz=rate, robot=robot)
    server = None
    factory = None
    if not no_viewer:
        from t2r_toolkit.collect.view import CollectView
        from t2r_toolkit.viewer import serve

        # a browser's speculative connections that close before their request are harmless: no tracebacks
        logging.getLogger("websockets.server").setLevel(logging.CRITICAL)
        server = serve(host=host, port=port)
        factory = CollectView.factory(server)
    try:
        collector = Collector(options, viewer_factory=factory)
    except BaseException:
        if server is not None:
            server.stop()
        raise
    collector.on_summary = lambda s: None if json_out else typer.echo("\n".join(s.lines()))
    if server is not None:
        shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
        typer.echo(f"viewer: http://{shown}:{server.get_port()}", err=True)
        if host not in ("127.0.0.1", "localhost", "::1"):
            typer.echo(f"note: the viewer listens on {host or 'every interface'}: other machines can open it", err=True)
        if not auto:
            typer.echo("press Start in the viewer to record an episode; Ctrl-C to finish", err=True)

    def on_signal(signum: int, _frame: Any) -> None:
        if collector.stop_reason is not None:  # second signal: close the file now
            collector.abort()
            raise SystemExit(128 + signum)
        collector.stop(signal.Signals(signum).name)

    previous = {}
    if threading.current_thread() is threading.main_thread():
        # with a real robot a hang-up (a closed terminal) must end in torque off too
        for sig in (signal.SIGINT, signal.SIGTERM) + ((signal.SIGHUP,) if robot else ()):
            previous[sig] = signal.signal(sig, on_signal)
    progress = None if quiet else _Progress(collector)
    try:
        if progress is not None:
            progress.start()
        summaries = collector.run()
    finally:
        if progress is not None:
            progress.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if server is not None:
            server.stop()
    if json_out:
        sys.stdout.write(json.dumps([s.as_dict() for s in summaries], indent=2) + "\n")
    kept = [s for s in summaries if s.kept]
    typer.echo(f"{len(kept)} episode(s) kept in {out} (stopped: {collector.stop_reason})", err=True)


class _Progress:
    """One status line per second on stderr, from its own thread (the loop never prints)."""

    def __init__(self, collector: Collector):
        self.collector = collector
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="collect progress", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def _run(self) -> None:
        start = time.monotonic()
        while not self._stop.wait(PROGRESS_INTERVAL) and self.collector.stop_reason is None:
            sys.stderr.write(progress_line(time.monotonic() - start, self.collector.status()) + "\n")
            sys.stderr.flush()


def progress_line(elapsed: float, status: dict) -> str:
    """``  12.0 s  59.8 Hz  compute p95 4.1 ms  recording 1 (5.2 s)  stale: pose:tcp://.../object``"""
    p95 = status["latency_ms"]["compute"][1]
    episode = status["episode"] + ("" if status["episode_s"] is None else f" ({status['episode_s']:.1f} s)")
    stale = [s["name"] for s in status["streams"] if s["stale"] and not s["ended"]]
    rate = status["rate_hz"]
    return (f"{elapsed:6.1f} s  {rate if math.isfinite(rate) else 0:5.1f} Hz  compute p95 {p95:.1f} ms  {episode}"
            + (f"  stale: {', '.join(stale)}" if stale else ""))

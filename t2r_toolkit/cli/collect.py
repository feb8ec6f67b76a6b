"""``t2r collect``: demonstrate while seeing, live, how the target hand(s) would touch the object.

Runs `t2r_toolkit.collect.Collector`: the sources (default: the synthetic demonstrator) are retargeted to every
``--hand``, each hand is simulated with the tracked object, and the viewer (http://127.0.0.1:PORT) shows the
region contacts against the human's touch. Episodes are one MCAP each in ``--out``; recording starts at once
(``--wait-for-start``: when Start is pressed in the viewer). Ctrl-C, SIGTERM or SIGHUP (the terminal or SSH
session went away) finalises the open episode (a second signal closes its file at once); a summary per episode is
printed as its file is closed, and a note when the sources ended before ``--duration`` or ``--episodes`` was
reached. A file that cannot be written (the folder, a full disk) stops the collection: that episode is never
reported kept, and the command exits 2 with one line saying why.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TextIO

import typer

from t2r_toolkit.cli.hands import ALLOW_OUTSIDE_HELP, COLLISION_HELP
from t2r_toolkit.cli.output import HANGUP_SIGNALS, emit_json, say, stdout_to_stderr
from t2r_toolkit.errors import T2RError
from t2r_toolkit.retarget import DEFAULT as DEFAULT_RETARGETER

if TYPE_CHECKING:
    from t2r_toolkit.collect import Collector, EpisodeSummary

PROGRESS_INTERVAL = 1.0
"""Seconds between progress lines on stderr."""


def collect(
    hand: Annotated[list[str] | None, typer.Option("--hand", help="Target hand: a registered name or alias, or a "
                                                   "hand file (.toml); repeat for several side by side.")] = None,
    allow_outside: Annotated[bool, typer.Option("--allow-outside", help=ALLOW_OUTSIDE_HELP)] = False,
    collision: Annotated[str | None, typer.Option("--collision", help=COLLISION_HELP)] = None,
    source: Annotated[list[str] | None, typer.Option(
        "--source", help="Sensor driver URI (repeat to fuse several); default synthetic:pick (the simulated "
                         "demonstrator).")] = None,
    retargeter: Annotated[str | None, typer.Option(help="Registered retargeter: kinematic:contact (object-aware: "
                                                        "fingertips the human holds on the tracked object are put "
                                                        "on it), kinematic (the hand motion alone), student (the "
                                                        "hand's distilled one) or student:RUN; default: the hands' "
                                                        "student where one ships that beats kinematic:contact on "
                                                        "held-out demonstrations, else kinematic:contact.")] = None,
    task: Annotated[str | None, typer.Option(help="Task scene; default: the one the sources name.")] = None,
    object_name: Annotated[str | None, typer.Option("--object", help="Object of the task.")] = None,
    seed: Annotated[int | None, typer.Option(help="Scene seed; default: the sources' seed, else 0.")] = None,
    layout: Annotated[str | None, typer.Option(help="Glove tactile layout (name or .toml).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the episode files.")] = Path("demos"),
    episodes: Annotated[int | None, typer.Option(help="Stop after this many kept episodes.")] = None,
    duration: Annotated[float | None, typer.Option(
        "--duration", "-d", help="Length of each episode [s]; episodes then start and stop by themselves.")] = None,
    rate: Annotated[float | None, typer.Option("--rate", help="Loop rate [Hz]; default 60.")] = None,
    no_viewer: Annotated[bool, typer.Option("--no-viewer", help="Run headless (one episode unless --episodes).")]
    = False,
    wait_for_start: Annotated[bool, typer.Option("--wait-for-start", help="Record only when Start is pressed in the "
                                                                          "viewer (default: at once).")] = False,
    host: Annotated[str, typer.Option(help="Viewer address; loopback unless you mean to share it.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Viewer port (0: a free one).")] = 8080,
    json_out: Annotated[bool, typer.Option("--json", help="Print the episode summaries as JSON on stdout.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress on stderr.")] = False,
    robot: Annotated[str | None, typer.Option("--robot", help="Mirror the first hand on this real robot, e.g. "
                                              "dynamixel:/dev/ttyUSB0 (docs/real-robot.md).")] = None,
) -> None:
    """Collect demonstrations with live robot-touch feedback (Ctrl-C finishes the open episode)."""
    from t2r_toolkit.collect import CollectOptions

    if wait_for_start and no_viewer:
        raise T2RError("--wait-for-start needs the viewer's Start button; drop --no-viewer or --wait-for-start")
    # the defaults the help names (--source, --rate) are CollectOptions' own: left out here, not repeated
    given = {"sources": tuple(source) if source else None, "rate_hz": rate}
    if retargeter is None:
        from t2r_toolkit.hands.spec import find_hand
        from t2r_toolkit.retarget import default_for

        defaults = {default_for(find_hand(h, allow_outside=allow_outside, collision=collision))
                    for h in hand or ("leap",)}
        retargeter = defaults.pop() if len(defaults) == 1 else DEFAULT_RETARGETER  # one retargeter for all hands
    options = CollectOptions(hands=tuple(hand or ("leap",)), allow_outside=allow_outside, collision=collision,
                             retargeter=retargeter,
                             task=task, object=object_name,
                             seed=seed, layout=layout, out=out,
                             episodes=episodes if episodes is not None else (1 if no_viewer else None),
                             duration=duration, auto_start=not wait_for_start, robot=robot,
                             **{key: value for key, value in given.items() if value is not None})
    with stdout_to_stderr() as stdout:  # a library's banner (viser's) must not mix into the summaries or JSON
        collector, summaries = _run(options, viewer=not no_viewer, host=host, port=port,
                                    stdout=None if json_out else stdout, quiet=quiet)
        if json_out:
            emit_json([s.as_dict() for s in summaries], file=stdout)
    for note in shortfall_notes(options, summaries, collector.stop_reason):
        say(f"note: {note}", err=True)
    kept = [s for s in summaries if s.kept]
    say(f"{len(kept)} episode(s) kept in {out} (stopped: {collector.stop_reason})", err=True)
    failed = next((s.error for s in summaries if s.error), None) or collector.recorder.error
    if failed is not None:
        from t2r_toolkit.demo.format import DemoError

        raise DemoError(f"recording failed: {failed} (the file keeps what reached the disk; not kept)")


def _run(options, *, viewer: bool, host: str, port: int, stdout: TextIO | None, quiet: bool
         ) -> tuple[Collector, list[EpisodeSummary]]:
    """Run the collector (with the viewer's server); each episode's summary goes to ``stdout`` as it ends."""
    from t2r_toolkit.collect import Collector

    server = None
    factory = None
    if viewer:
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
    # every line through `say`: after SIGHUP the terminal may be gone, and the files must still be finalised
    collector.on_summary = None if stdout is None else lambda s: say("\n".join(s.lines()), file=stdout)
    if server is not None:
        shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
        say(f"viewer: http://{shown}:{server.get_port()}", err=True)
        if host not in ("127.0.0.1", "localhost", "::1"):
            say(f"note: the viewer listens on {host or 'every interface'}: other machines can open it", err=True)
        if options.auto_start:
            say("recording; Stop, Keep and Discard in the viewer, Ctrl-C to finish", err=True)
        else:
            say("press Start in the viewer to record an episode; Ctrl-C to finish", err=True)

    def on_signal(signum: int, _frame: Any) -> None:
        if collector.stop_reason is not None:  # second signal: close the file now
            collector.abort()
            raise SystemExit(128 + signum)
        collector.stop(signal.Signals(signum).name)

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for name in HANGUP_SIGNALS:  # a hang-up (a closed terminal) finalises like SIGTERM, and turns a robot off
            sig = getattr(signal, name)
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
    return collector, summaries


def shortfall_notes(options, summaries: list[EpisodeSummary], stop_reason: str | None) -> list[str]:
    """What the run did not do that was asked for, because the sources ended: an episode shorter than
    ``--duration``, fewer episodes than ``--episodes``, none at all (Start never pressed)."""
    if stop_reason != "sources ended":
        return []
    notes = []
    if not options.auto_start and not summaries:
        notes.append("the sources ended before Start was pressed: no episode was recorded (--wait-for-start)")
    if options.duration is not None:
        for s in summaries:
            if s.stopped_by == "sources ended" and s.duration_s < options.duration - 0.05:
                notes.append(f"the sources ended {s.duration_s:.1f} s into episode {s.index}, before its "
                             f"--duration {options.duration:g} s")
    kept = sum(1 for s in summaries if s.kept)
    if options.episodes is not None and kept < options.episodes:
        notes.append(f"the sources ended after {kept} of the {options.episodes} episodes asked (--episodes)")
    return notes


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
            if not say(progress_line(time.monotonic() - start, self.collector.status()), err=True):
                return  # the terminal is gone


def progress_line(elapsed: float, status: dict) -> str:
    """``  12.0 s  59.8 Hz  compute p95 4.1 ms  recording 1 (5.2 s)  stale: pose:tcp://.../object``"""
    p95 = status["latency_ms"]["compute"][1]
    episode = status["episode"] + ("" if status["episode_s"] is None else f" ({status['episode_s']:.1f} s)")
    stale = [s["name"] for s in status["streams"] if s["stale"] and not s["ended"]]
    rate = status["rate_hz"]
    return (f"{elapsed:6.1f} s  {rate if math.isfinite(rate) else 0:5.1f} Hz  compute p95 {p95:.1f} ms  {episode}"
            + (f"  stale: {', '.join(stale)}" if stale else ""))

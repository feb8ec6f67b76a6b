"""``t2r demo``: inspect demonstration files (streams, rates, gaps, metadata, contact fractions); synthesize some."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from t2r_toolkit.cli.output import emit_json, table
from t2r_toolkit.cli.synth import synth

if TYPE_CHECKING:
    from t2r_toolkit.demo.model import Demo

log = logging.getLogger(__name__)

app = typer.Typer(help="Demonstration files (MCAP): inspect them, synthesize some.", no_args_is_help=True)
app.command("synth")(synth)

GAP_FACTOR = 3.0
"""A gap is an interval longer than this many median periods."""


def _finite(x: float, digits: int = 3) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), digits)


def contact_fractions(demo: Demo, topic: str = "/human/taxels") -> tuple[dict[str, float] | None, str]:
    """(region -> fraction of frames in contact, note); None with the reason when it cannot be computed."""
    from t2r_toolkit.sensors.touch import human_touch

    if not demo.metadata.get("layout"):
        return None, "no tactile layout named in the metadata"
    if topic not in demo or len(demo[topic]) == 0:
        return None, f"no {topic} stream"
    try:
        touch = human_touch(demo, topic)
    except Exception as exc:  # noqa: BLE001 - reported in the output, not fatal: the rest of the info stands
        return None, f"layout {demo.metadata['layout']!r}: cannot compute contact fractions: {exc}"
    fractions = {r: float(f) for r, f in zip(touch.layout.region_names, touch.contact.mean(axis=0))}
    return fractions, f"layout {touch.layout.name}, thresholds: {touch.source}"


def describe(demo: Demo) -> dict[str, Any]:
    """Everything ``t2r demo info`` shows, as JSON-ready values."""
    import numpy as np

    streams = {}
    for topic, s in demo.streams.items():
        gaps = demo.gaps(topic, GAP_FACTOR) if len(s) > 1 else np.zeros((0, 2))
        streams[topic] = {
            "messages": len(s),
            "rate_hz": _finite(demo.rate(topic), 2) if len(s) > 1 else None,
            "dtype": s.data.dtype.str,
            "shape": list(s.data.shape[1:]),
            "start_s": _finite(float(np.min(s.t)) - demo.t0) if len(s) else None,
            "gaps": len(gaps),
            "longest_gap_s": _finite(float(np.max(gaps[:, 1] - gaps[:, 0]))) if len(gaps) else None,
            "device_clock": bool(np.isfinite(s.t_device).any()),
        }
    fractions, note = contact_fractions(demo)
    return {
        "file": str(demo.path),
        "complete": demo.complete,
        "damaged": [{"start_byte": a, "end_byte": b} for a, b in demo.damaged],
        "messages_lost": demo.lost,
        "duration_s": _finite(demo.duration),
        "messages": sum(len(s) for s in demo.streams.values()),
        "streams": streams,
        "metadata_keys": sorted(demo.metadata),
        "attachments": {name: len(data) for name, data in demo.attachments.items()},
        "foxglove_channels": {topic: {"schema": e.schema_name, "messages": len(e)} for topic, e in demo.encoded.items()},
        "contact_fractions": fractions,
        "contact_note": note,
    }


@app.command("info")
def info(file: Annotated[Path, typer.Argument(help="A demonstration file (.mcap).")],
         as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False) -> None:
    """Streams (messages, rate, gaps), duration, metadata keys, attachments and human contact fractions."""
    from t2r_toolkit.demo.reader import read_demo

    d = describe(read_demo(file))
    if as_json:
        emit_json(d)
        return
    state = "complete" if d["complete"] else "INCOMPLETE (no footer; read up to the last complete chunk)"
    if d["damaged"]:
        lost = "" if d["messages_lost"] is None else f", {d['messages_lost']} messages lost"
        stretches = ", ".join(f"{s['start_byte']}-{s['end_byte']}" for s in d["damaged"])
        state += f"; DAMAGED: {len(d['damaged'])} stretch(es) skipped (bytes {stretches}){lost}, the rest read"
    typer.echo(f"{d['file']}: {state}")
    typer.echo(f"duration {d['duration_s']} s, {len(d['streams'])} streams, {d['messages']} messages")
    rows = [(topic, s["messages"], "-" if s["rate_hz"] is None else f"{s['rate_hz']:.2f}", s["dtype"],
             "x".join(map(str, s["shape"])) or "-", s["gaps"],
             "-" if s["longest_gap_s"] is None else f"{s['longest_gap_s']:.3f}")
            for topic, s in d["streams"].items()]
    typer.echo(table(["STREAM", "MESSAGES", "RATE_HZ", "DTYPE", "SHAPE", "GAPS", "LONGEST_GAP_S"], rows,
                     right=(1, 2, 5, 6)))
    typer.echo(f"metadata: {', '.join(d['metadata_keys']) or '(none)'}")
    attachments = ", ".join(f"{n} ({size} B)" for n, size in d["attachments"].items())
    typer.echo(f"attachments: {attachments or '(none)'}")
    if d["foxglove_channels"]:  # camera images (`t2r_toolkit.demo.images`)
        typer.echo("foxglove channels: " + ", ".join(f"{topic} {c['messages']} ({c['schema']})"
                                                     for topic, c in d["foxglove_channels"].items()))
    if d["contact_fractions"] is None:
        typer.echo(f"contacts: {d['contact_note']}")
    else:
        typer.echo(f"contacts ({d['contact_note']}):")
        typer.echo(table(["REGION", "IN_CONTACT"], [(r, f"{100 * f:.1f}%") for r, f in d["contact_fractions"].items()],
                         right=(1,)))

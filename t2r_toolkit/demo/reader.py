"""Reading a demonstration file back (`read_demo`), also one cut short by a crash or with a damaged chunk."""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.demo.format import ENCODING, HEADER, METADATA_RECORD, RAW_KINDS, DemoError
from t2r_toolkit.demo.model import Demo, EncodedStream, Stream, best_clock

log = logging.getLogger(__name__)


def read_demo(path: str | os.PathLike) -> Demo:
    """Read a demonstration file, past damage: a file cut short by a crash is read up to its last whole chunk, a
    damaged chunk is skipped and counted (`Demo.damaged`, `Demo.lost`) and the chunks after it are read.

    Reads sequentially (`t2r_toolkit.demo.scan`; no summary or index needed) and logs a warning with what was
    recovered. Not an MCAP file, or a channel whose metadata does not say how to read it -> `DemoError`.
    """
    from mcap.exceptions import InvalidMagic
    from mcap.records import Attachment, Channel, Message, Metadata, Schema, Statistics

    from t2r_toolkit.demo.scan import MAGIC as MAGIC_BYTES
    from t2r_toolkit.demo.scan import Scan, scan

    path = Path(path)
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    payloads: dict[int, list[Message]] = {}
    meta_records: list[Metadata] = []
    attachments: dict[str, bytes] = {}
    written: int | None = None
    state = Scan()
    try:
        for record in scan(path, state):
            if isinstance(record, Message):
                payloads.setdefault(record.channel_id, []).append(record)
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Metadata):
                meta_records.append(record)
            elif isinstance(record, Attachment):
                attachments[record.name] = bytes(record.data)
            elif isinstance(record, Statistics):
                written = record.message_count
    except InvalidMagic:
        raise DemoError(f"{path}: not an MCAP file (bad magic bytes)") from None
    except OSError as exc:
        raise DemoError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if state.end <= len(MAGIC_BYTES) and not state.complete:  # not even the header record
        raise DemoError(f"{path}: not an MCAP file ({state.problem or 'nothing after the magic bytes'})")
    unknown = sum(len(v) for cid, v in payloads.items() if cid not in channels)  # their channel was in a lost chunk
    streams, skipped = _decode_streams(channels, payloads, path)
    encoded = _encoded_streams(channels, schemas, payloads, path)
    metadata = _decode_metadata(meta_records)
    read = sum(len(v) for v in payloads.values())
    lost = None if written is None else max(0, written - read) + unknown
    demo = Demo(streams, metadata, attachments, path, state.complete, tuple(state.damaged), lost, encoded)
    if state.damaged:
        stretches = ", ".join(f"{a}-{b}" for a, b in state.damaged)
        log.warning("%s: damaged: skipped %d stretch(es) of bytes (%s)%s; read everything else", path,
                    len(state.damaged), stretches, "" if lost is None else f", {lost} messages lost")
    if not state.complete:
        n = sum(len(s) for s in streams.values())
        log.warning("%s: incomplete file (%s, no footer): recovered %d messages in %d streams, %.2f s, "
                    "up to byte %d of %d; the rest is lost", path, state.problem or "no footer", n, len(streams),
                    demo.duration, state.end, path.stat().st_size)
    if skipped:
        log.warning("%s: skipped %d messages of the wrong size", path, skipped)
    if unknown:
        log.warning("%s: skipped %d messages whose channel was in a damaged stretch", path, unknown)
    return demo


def channel_layout(topic: str, meta: Mapping[str, str], path: Path | str) -> tuple[np.dtype, tuple[int, ...]]:
    """(dtype, per-message shape) from a channel's metadata; a `DemoError` naming the file, the channel and the
    field when they do not describe raw array bytes."""
    where = f"{path}: channel {topic!r}"
    for key in ("dtype", "shape"):
        if key not in meta:
            raise DemoError(f"{where}: no {key!r} in its metadata (keys: {', '.join(meta) or 'none'})")
    try:
        dtype = np.dtype(meta["dtype"])
    except (TypeError, ValueError, SyntaxError):
        raise DemoError(f"{where}: dtype {meta['dtype']!r} is not a numpy dtype") from None
    if dtype.kind not in RAW_KINDS or dtype.itemsize == 0:
        raise DemoError(f"{where}: dtype {meta['dtype']!r} cannot be read from raw bytes; expected numbers, bools "
                        "or strings")
    try:
        shape = json.loads(meta["shape"])
    except (TypeError, ValueError):
        shape = None
    if (not isinstance(shape, list) or len(shape) > 32
            or not all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n < 2**31 for n in shape)
            or math.prod(shape) * dtype.itemsize >= 2**31):
        raise DemoError(f"{where}: shape {meta['shape']!r} is not a list of sizes, e.g. [21, 3]")
    return dtype, tuple(shape)


def _decode_streams(channels: dict, payloads: dict, path: Path) -> tuple[dict[str, Stream], int]:
    streams: dict[str, Stream] = {}
    skipped = 0
    for cid, channel in channels.items():
        if channel.message_encoding != ENCODING:
            continue  # `_encoded_streams`
        meta = dict(channel.metadata)
        dtype, shape = channel_layout(channel.topic, meta, path)
        size = HEADER.size + dtype.itemsize * math.prod(shape)
        chunks = [m.data for m in payloads.get(cid, [])]
        good = [p for p in chunks if len(p) == size]
        skipped += len(chunks) - len(good)
        record = np.dtype([("t_device", "<f8"), ("t_host", "<f8"), ("data", dtype, shape)])
        table = np.frombuffer(b"".join(good), dtype=record)
        t_device = table["t_device"].copy()
        t_host = table["t_host"].copy()
        streams[channel.topic] = Stream(channel.topic, best_clock(t_device, t_host), t_host, t_device,
                                        np.ascontiguousarray(table["data"]), meta)
    return streams, skipped


def _encoded_streams(channels: dict, schemas: dict, messages: dict, path: Path) -> dict[str, EncodedStream]:
    """The channels in other encodings (Foxglove's protobuf schemas), their messages as stored."""
    out: dict[str, EncodedStream] = {}
    for cid, channel in channels.items():
        if channel.message_encoding == ENCODING:
            continue
        schema = schemas.get(channel.schema_id)
        if schema is None:
            log.warning("%s: skipping topic %s: its schema record was lost", path, channel.topic)
            continue
        records = messages.get(cid, [])
        t_host = np.array([m.log_time for m in records], np.float64) / 1e9
        publish = np.array([m.publish_time for m in records], np.float64) / 1e9
        t_device = np.where(publish == t_host, np.nan, publish)
        out[channel.topic] = EncodedStream(channel.topic, channel.message_encoding, schema.name, bytes(schema.data),
                                           t_host, t_device, tuple(bytes(m.data) for m in records),
                                           dict(channel.metadata))
    return out


def _decode_metadata(records: list) -> dict[str, Any]:
    metadata: dict[str, Any] = {}
    for record in records:
        if record.name == METADATA_RECORD:
            for key, text in record.metadata.items():
                try:
                    metadata[key] = json.loads(text)
                except json.JSONDecodeError:
                    metadata[key] = text
        else:
            metadata.setdefault(record.name, {}).update(record.metadata)
    return metadata

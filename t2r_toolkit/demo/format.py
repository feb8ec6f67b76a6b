"""The demonstration: one MCAP file of timestamped streams, its in-memory model, and resampling.

    with DemoWriter("grasp.mcap", metadata={"task": "pick", "object": "mug"}) as out:
        out.write_frame(hand_frame)                     # -> /human/wrist, /human/keypoints
        out.write("/robot/contacts", contacts, t_host=t)
    demo = read_demo("grasp.mcap")                      # also reads a file cut short by a crash
    demo["/human/wrist"].data                           # (N, 7) [x y z qw qx qy qz], metres
    grid = demo.resample(30.0)                          # every stream on one 30 Hz clock

Encoding ``t2r.array/v1`` (see ``docs/file-format.md``): every message is a 16-byte header,
``t_device`` and ``t_host`` as little-endian float64 seconds, followed by the raw little-endian
bytes of one C-ordered array whose dtype and shape are fixed per channel and written in the
channel metadata (``dtype``, ``shape``). MCAP ``log_time`` is the host time [ns], ``publish_time``
the device time [ns] (the host time when the device sends none).

A clock that is not a time in seconds MCAP can hold (0 to `MAX_TIME_S`; a device time in microseconds is
10^6 times too large) is never written: such a ``t_device`` is stored as none (NaN), such a ``t_host`` as
the writer's clock, each counted (metadata ``timestamps_replaced``) and warned about once per topic. Any
failure to write (disk full, file too large, a device gone) ends the writer: `DemoWriter.error` says why,
the file keeps what reached the disk before (read it with `read_demo`) and every later call raises it.
"""

from __future__ import annotations

import json
import logging
import math
import os
import struct
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Self

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.jsonio import dumps
from t2r_toolkit.types import (ChannelsFrame, Frame, HandMotionFrame, ImageFrame, JointsFrame, ObjectPoseFrame,
                               TaxelFrame)

log = logging.getLogger(__name__)

ENCODING = "t2r.array/v1"
"""MCAP message (and schema) encoding of every channel the toolkit writes."""
PROFILE = "t2r"
METADATA_RECORD = "t2r.demo"
"""Name of the MCAP metadata records holding the demo's metadata, one JSON value per key."""
HEADER = struct.Struct("<dd")
"""Per-message header: t_device [s] (NaN when none), t_host [s]."""
MAX_TIME_S = (2**64 - 1) / 1e9
"""[s] the latest time an MCAP record holds (unsigned 64-bit nanoseconds: year 2554)."""
RAW_KINDS = "biufcSU"
"""numpy dtype kinds a channel may hold (raw bytes: no objects, no records)."""
INTERPOLATIONS = ("se3", "so3", "linear", "hold")


class DemoError(T2RError):
    """A demonstration file cannot be written or read (not MCAP, wrong shape, closed writer)."""


@dataclass(frozen=True)
class StreamSpec:
    """What a topic holds: per-message dtype and shape, and how `Demo.resample` treats it."""

    dtype: str
    shape: tuple[int, ...] | None
    """Per-message shape; None = taken from the first message."""
    interp: str
    """``se3`` (7-vector pose), ``so3`` (wxyz quaternion), ``linear`` or ``hold`` (zero-order)."""


# The toolkit's topics. Others are open: `DemoWriter.write` creates any topic on first use.
TOPICS: dict[str, StreamSpec] = {
    "/human/wrist": StreamSpec("<f8", (7,), "se3"),
    "/human/keypoints": StreamSpec("<f8", (21, 3), "linear"),
    "/human/ergonomics": StreamSpec("<f8", (20,), "linear"),
    "/human/taxels": StreamSpec("|u1", (256,), "hold"),
    "/human/imu": StreamSpec("<f8", (4,), "so3"),
    "/object/pose": StreamSpec("<f8", (7,), "se3"),
    "/robot/joints": StreamSpec("<f8", None, "linear"),
    "/robot/joint_velocity": StreamSpec("<f8", None, "linear"),
    "/robot/joint_effort": StreamSpec("<f8", None, "linear"),
    "/robot/tactile": StreamSpec("<f8", None, "linear"),
    "/robot/targets": StreamSpec("<f8", None, "linear"),
    "/robot/contacts": StreamSpec("|b1", None, "hold"),
}

# frame type -> (field, topic) in write order; the first field is the frame's primary stream.
FRAME_FIELDS: dict[type, tuple[tuple[str, str], ...]] = {
    HandMotionFrame: (("wrist", "/human/wrist"), ("keypoints", "/human/keypoints"), ("ergonomics", "/human/ergonomics")),
    TaxelFrame: (("taxels", "/human/taxels"), ("imu_wxyz", "/human/imu")),
    ObjectPoseFrame: (("pose", "/object/pose"),),
    JointsFrame: (("position", "/robot/joints"), ("velocity", "/robot/joint_velocity"), ("effort", "/robot/joint_effort")),
    ChannelsFrame: (("channels", "/robot/tactile"),),
}
# frame type -> its attribute that is constant per channel (stored in channel metadata)
FRAME_CONSTANT = {HandMotionFrame: "side", TaxelFrame: "sensor_type", ObjectPoseFrame: "object_id"}


def _spec_for(topic: str, array: np.ndarray, interp: str | None) -> StreamSpec:
    known = TOPICS.get(topic)
    if known is not None:
        return replace(known, shape=known.shape or array.shape, interp=interp or known.interp)
    dtype = array.dtype.newbyteorder("<") if array.dtype.byteorder == ">" else array.dtype
    if interp is None:
        interp = "linear" if dtype.kind in "fc" else "hold"
    return StreamSpec(dtype.str, array.shape, interp)


def _media_type(name: str) -> str:
    suffix = Path(name).suffix.lower()
    return {".toml": "application/toml", ".json": "application/json", ".txt": "text/plain",
            ".xml": "application/xml", ".npy": "application/x-npy"}.get(suffix, "application/octet-stream")


@dataclass
class _Channel:
    id: int
    topic: str
    dtype: np.dtype
    shape: tuple[int, ...]
    sequence: int = 0


class DemoWriter:
    """Writes a demonstration MCAP file, chunk by chunk, so that a crash loses at most the open chunk.

    ``metadata`` (task, object, hand, layout, operator, calibration such as ``T_world_cam`` and
    tactile thresholds; JSON-serialisable values, numpy arrays allowed) and ``attachments``
    (name -> bytes: hand/layout spec files, calibration files) are written first. A chunk is
    closed and flushed to the OS when it spans ``chunk_seconds`` of host time (data or wall
    clock) or holds ``chunk_bytes``; ``fsync=True`` also survives power loss.
    Thread-safe; `close` may be called from a signal handler (see `close`). A failure to write sets
    ``error`` and raises it as a `DemoError`, now and on every later call (see the module docstring).
    """

    def __init__(self, path: str | os.PathLike, *, metadata: Mapping[str, Any] | None = None,
                 attachments: Mapping[str, bytes] | None = None, chunk_seconds: float = 0.25,
                 chunk_bytes: int = 512 * 1024, compression: str = "zstd", fsync: bool = False):
        from mcap.writer import CompressionType, Writer

        try:
            kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        except KeyError:
            raise DemoError(f"unknown compression {compression!r}; expected zstd, lz4 or none") from None
        self.path = Path(path)
        self.chunk_seconds = float(chunk_seconds)
        self.chunk_bytes = int(chunk_bytes)
        self.fsync = fsync
        self.error: str | None = None
        """Why writing failed (the file holds what was written before), or None."""
        self.replaced: dict[str, dict[str, int]] = {}
        """topic -> {"t_device" | "t_host": messages whose clock was replaced} (see the module docstring)."""
        try:
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise DemoError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        # chunk boundaries are ours (whole frames, time-based): the library's size trigger never fires
        self._mcap = Writer(self._file, chunk_size=1 << 62, compression=kind)
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[str, int] = {}
        """Schema name -> id of the schemas in other encodings (one record per schema)."""
        self._topic_of: dict[tuple, str] = {}
        self._lock = threading.Lock()
        self._owner: int | None = None
        self._close_pending = False
        self._closed = False
        self._chunk_bytes = 0
        self._chunk_t0: float | None = None
        self._chunk_wall0 = time.monotonic()
        self.messages = 0
        try:
            self._mcap.start(profile=PROFILE, library="t2r-toolkit (mcap-python)")
            self._mcap.add_metadata("t2r.format", {"encoding": ENCODING, "version": "1"})
            if metadata:
                self.add_metadata(dict(metadata))
            for name, data in (attachments or {}).items():
                self.add_attachment(name, data)
            self._mcap.flush()
        except DemoError:
            self._close_file()
            raise
        except Exception as exc:  # noqa: BLE001 - any failure to write ends the writer (module docstring)
            raise self._failed(exc) from None

    # -- context and closing ----------------------------------------------------------------------
    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {topic: ch.sequence for topic, ch in list(self._channels.items())}  # a snapshot: writers may add topics

    def close(self) -> None:
        """Finish the file (last chunk, summary, index, footer) and close it; idempotent.

        Safe from a signal handler: if the signal interrupted a `write` in this same thread, the
        close is deferred to the end of that write instead of corrupting it; a write in another
        thread is waited for.
        """
        if self._closed:
            return
        if self._owner == threading.get_ident():
            self._close_pending = True
            return
        if not self._lock.acquire(timeout=5.0):  # interrupted between acquire and owner assignment
            self._close_pending = True
            return
        self._owner = threading.get_ident()
        try:
            self._finish()
        finally:
            self._owner = None
            self._lock.release()

    def _finish(self) -> None:
        if self._closed:
            return
        try:
            if self.replaced:
                self._mcap.add_metadata(METADATA_RECORD, {"timestamps_replaced": json.dumps(self.replaced)})
            self._mcap.finish()
            self._file.flush()
            if self.fsync:
                os.fsync(self._file.fileno())
        except Exception as exc:  # noqa: BLE001 - as in _run
            raise self._failed(exc) from None
        self._closed = True
        self._file.close()
        log.info("%s: %d messages in %d streams", self.path, self.messages, len(self._channels))

    def _failed(self, exc: BaseException) -> DemoError:
        """End the writer after a failure to write: the file keeps what reached the disk, without a footer."""
        if self.error is None:
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else f"{type(exc).__name__}: {exc}"
            self.error = f"{self.path}: cannot write: {why}"
            self._closed = True
            self._close_file()
        return DemoError(self.error)

    def _close_file(self) -> None:
        try:
            self._file.close()
        except OSError:  # the buffered tail that could not be written is lost either way; the fd is closed
            pass

    def _enter(self) -> None:
        self._lock.acquire()
        self._owner = threading.get_ident()
        if self._closed:
            self._exit()
            raise DemoError(self.error or f"{self.path}: the demo writer is closed")

    def _run(self, work, *args: Any) -> None:
        """``work(*args)`` holding the writer; a failure other than a `DemoError` (a user mistake) ends the writer."""
        self._enter()
        try:
            work(*args)
        except DemoError:
            raise
        except Exception as exc:  # noqa: BLE001 - any failure to write ends the writer, with its reason
            raise self._failed(exc) from None
        finally:
            self._exit()

    def _exit(self) -> None:
        try:
            if self._close_pending and not self._closed:
                self._finish()
        finally:
            self._owner = None
            self._lock.release()

    def _between_chunks(self, write, *args: Any) -> None:
        """A metadata or attachment record: after the open chunk, and handed to the OS at once (a crash keeps it)."""
        self._end_chunk()
        write(*args)
        self._mcap.flush()

    # -- metadata and attachments ----------------------------------------------------------------
    def add_metadata(self, values: Mapping[str, Any]) -> None:
        """Add metadata keys (later records override earlier keys on reading)."""
        try:
            record = {str(k): dumps(v) for k, v in values.items()}  # NaN as null: the record stays JSON
        except TypeError as exc:
            raise DemoError(f"{self.path}: metadata: {exc}") from None
        self._run(self._between_chunks, self._mcap.add_metadata, METADATA_RECORD, record)

    def add_attachment(self, name: str, data: bytes, media_type: str | None = None) -> None:
        now = time.time_ns()
        self._run(self._between_chunks, self._mcap.add_attachment, now, now, name, media_type or _media_type(name),
                  bytes(data))

    # -- messages --------------------------------------------------------------------------------
    def write(self, stream: str, data: Any, t_device: float = math.nan, t_host: float | None = None, *,
              interp: str | None = None) -> None:
        """Append one message to topic ``stream`` (created on first use with this dtype and shape).

        ``data`` is array-like, or a single-array frame (its array and clocks are used);
        ``interp`` overrides how `Demo.resample` treats a new topic (default: float -> linear, else hold).
        """
        if isinstance(data, Frame):
            fields = FRAME_FIELDS.get(type(data))
            if fields is None or type(data) is HandMotionFrame:
                raise DemoError(f"write({stream!r}, {type(data).__name__}): use write_frame for multi-array frames")
            t_device, t_host, data = data.t_device, data.t_host, getattr(data, fields[0][0])
        t_host = time.time() if t_host is None else float(t_host)
        self._run(self._write, stream, np.asarray(data), float(t_device), t_host, interp)

    def _write(self, stream: str, array: np.ndarray, t_device: float, t_host: float, interp: str | None) -> None:
        self._add(stream, array, t_device, t_host, interp, {})
        self._maybe_end_chunk(t_host)

    def write_frame(self, frame: Frame, *, source: str = "") -> None:
        """Write a `types.py` frame to its topics (a HandMotionFrame -> /human/wrist + /human/keypoints, ...).

        Frames of another ``source`` (or side, sensor type, object id) than the first writer of a
        topic go to ``TOPIC/1``, ``TOPIC/2``, ... so that two gloves never share a channel.
        """
        if isinstance(frame, ImageFrame):
            from t2r_toolkit.demo.images import image_messages

            self._run(self._write_encoded, image_messages(frame), frame, {"source": source, "camera": frame.camera})
            return
        fields = FRAME_FIELDS.get(type(frame))
        if fields is None:
            raise DemoError(f"no topics for frame type {type(frame).__name__}; use write(stream, array, ...)")
        self._run(self._write_frame, frame, fields, source)

    def _write_encoded(self, messages: list, frame: Frame, extra: dict[str, str]) -> None:
        """Messages in another encoding than `ENCODING` (Foxglove's schemas: `t2r_toolkit.demo.images`)."""
        t_host = frame.t_host if 0.0 <= frame.t_host < MAX_TIME_S else time.time()
        t_device = frame.t_device if math.isfinite(frame.t_device) and 0.0 <= frame.t_device < MAX_TIME_S else math.nan
        host_ns = int(t_host * 1e9)
        device_ns = int(t_device * 1e9) if math.isfinite(t_device) else host_ns
        for topic, (name, encoding, data), payload in messages:
            channel = self._channels.get(topic)
            if channel is None:
                schema_id = self._schemas.get(name)
                if schema_id is None:
                    schema_id = self._schemas[name] = self._mcap.register_schema(name=name, encoding=encoding,
                                                                                 data=data)
                cid = self._mcap.register_channel(topic=topic, message_encoding=encoding, schema_id=schema_id,
                                                  metadata=extra)
                channel = self._channels[topic] = _Channel(cid, topic, np.dtype("u1"), (len(payload),))
            self._mcap.add_message(channel.id, log_time=host_ns, data=payload, publish_time=device_ns,
                                   sequence=channel.sequence)
            channel.sequence += 1
            self.messages += 1
            self._chunk_bytes += len(payload) + 31
        if self._chunk_t0 is None:
            self._chunk_t0 = t_host
        self._maybe_end_chunk(t_host)

    def _write_frame(self, frame: Frame, fields: tuple, source: str) -> None:
        const_name = FRAME_CONSTANT.get(type(frame))
        const = getattr(frame, const_name) if const_name else None
        suffix = self._suffix(type(frame), source, const)
        extra = {"frame": type(frame).__name__, "group": type(frame).__name__ + suffix, "source": source}
        if const_name:
            extra[const_name] = str(const)
        for name, topic in fields:
            value = getattr(frame, name)
            if value is not None:
                self._add(topic + suffix, np.asarray(value), frame.t_device, frame.t_host, None,
                          dict(extra, field=name), base=topic)
        self._maybe_end_chunk(frame.t_host)

    def flush(self) -> None:
        """Close the open chunk now and hand it to the OS."""
        self._run(self._end_chunk)

    def poll(self) -> None:
        """Close the open chunk if it has been open for ``chunk_seconds`` of wall time (call when idle)."""
        if self._chunk_bytes and time.monotonic() - self._chunk_wall0 >= self.chunk_seconds:
            self.flush()

    def _suffix(self, kind: type, source: str, const: Any) -> str:
        key = (kind, source, const)
        if key not in self._topic_of:
            taken = sum(1 for k in self._topic_of if k[0] is kind)
            self._topic_of[key] = f"/{taken}" if taken else ""
        return self._topic_of[key]

    def _add(self, topic: str, array: np.ndarray, t_device: float, t_host: float, interp: str | None,
             extra: dict[str, str], base: str | None = None) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._register(topic, array, interp, extra, base or topic)
        if array.shape != channel.shape:
            raise DemoError(f"{topic}: message of shape {array.shape}, the stream holds {channel.shape}")
        if not 0.0 <= t_host < MAX_TIME_S:  # NaN fails too
            t_host = self._replace(topic, "t_host", t_host, time.time())
        if not (math.isnan(t_device) or abs(t_device) < MAX_TIME_S):
            t_device = self._replace(topic, "t_device", t_device, math.nan)
        payload = HEADER.pack(t_device, t_host) + array.astype(channel.dtype, copy=False).tobytes()
        host_ns = int(t_host * 1e9)
        device_ns = int(t_device * 1e9) if math.isfinite(t_device) and t_device >= 0 else host_ns
        self._mcap.add_message(channel.id, log_time=host_ns, data=payload, publish_time=device_ns,
                               sequence=channel.sequence)
        channel.sequence += 1
        self.messages += 1
        self._chunk_bytes += len(payload) + 31
        if self._chunk_t0 is None:
            self._chunk_t0 = t_host

    def _replace(self, topic: str, clock: str, value: float, by: float) -> float:
        """Count (and warn once per topic and clock) a clock value MCAP cannot hold; returns ``by``."""
        counts = self.replaced.setdefault(topic, {})
        if clock not in counts:
            log.warning("%s: %s: %s = %r s is not a time in seconds (0 to %.3g s); written as %s, and counted in the "
                        "metadata's timestamps_replaced", self.path, topic, clock, value, MAX_TIME_S,
                        "no device time" if clock == "t_device" else "the host's clock now")
        counts[clock] = counts.get(clock, 0) + 1
        return by

    def _register(self, topic: str, array: np.ndarray, interp: str | None, extra: dict[str, str],
                  base: str) -> _Channel:
        spec = _spec_for(base, array, interp)
        if spec.interp not in INTERPOLATIONS:
            raise DemoError(f"{topic}: unknown interpolation {spec.interp!r}; expected {', '.join(INTERPOLATIONS)}")
        dtype = np.dtype(spec.dtype)
        if dtype.kind not in RAW_KINDS or dtype.itemsize == 0:
            raise DemoError(f"{topic}: arrays of dtype {dtype} cannot be stored; expected numbers, bools or strings")
        schema = json.dumps({"dtype": dtype.str, "shape": list(spec.shape), "header": "<dd t_device t_host [s]"})
        schema_id = self._mcap.register_schema(name=ENCODING, encoding=ENCODING, data=schema.encode())
        meta = {"dtype": dtype.str, "shape": json.dumps(list(spec.shape)), "interp": spec.interp, **extra}
        cid = self._mcap.register_channel(topic=topic, message_encoding=ENCODING, schema_id=schema_id, metadata=meta)
        channel = _Channel(cid, topic, dtype, tuple(spec.shape))
        self._channels[topic] = channel
        return channel

    def _maybe_end_chunk(self, t_host: float) -> None:
        if (self._chunk_bytes >= self.chunk_bytes
                or t_host - (self._chunk_t0 if self._chunk_t0 is not None else t_host) >= self.chunk_seconds
                or time.monotonic() - self._chunk_wall0 >= self.chunk_seconds):
            self._end_chunk()

    def _end_chunk(self) -> None:
        if self._chunk_bytes:
            self._mcap.flush()
            if self.fsync:
                os.fsync(self._file.fileno())
        self._chunk_bytes = 0
        self._chunk_t0 = None
        self._chunk_wall0 = time.monotonic()

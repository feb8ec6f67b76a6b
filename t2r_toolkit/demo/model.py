"""A demonstration in memory: its streams (`Stream`), the `Demo`, and resampling onto one clock."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.demo.format import DemoError
from t2r_toolkit.geometry import continuous_quats, slerp


@dataclass(frozen=True, eq=False)
class Stream:
    """One topic of a demo: N messages with their clocks."""

    topic: str
    t: np.ndarray
    """(N,) float64 [s], the best clock: the device clock moved onto the host epoch, else the host clock."""
    t_host: np.ndarray
    """(N,) float64 [s], host receive time."""
    t_device: np.ndarray
    """(N,) float64 [s], device time; NaN where the device sends none."""
    data: np.ndarray
    """(N, ...) in the channel's dtype."""
    meta: dict[str, str] = field(default_factory=dict)
    """Channel metadata: dtype, shape, interp, and frame/field/group/source/side/... for frame topics."""
    valid: np.ndarray | None = None
    """(N,) bool after `Demo.resample`: False outside the stream's recorded span; None = all valid."""

    def __len__(self) -> int:
        return len(self.t)

    @property
    def interp(self) -> str:
        return self.meta.get("interp", "linear" if self.data.dtype.kind in "fc" else "hold")


def best_clock(t_device: np.ndarray, t_host: np.ndarray) -> np.ndarray:
    """(N,) [s]: the device clock shifted onto the host epoch by the smallest ``t_host - t_device``.

    The least-delayed sample fixes the offset (transport only ever adds latency), so the result
    keeps the device's spacing on the host's timeline; samples without device time keep t_host.
    """
    has = np.isfinite(t_device)
    if not has.any():
        return t_host.copy()
    offset = np.min(t_host[has] - t_device[has])
    return np.where(has, t_device + offset, t_host)


@dataclass(frozen=True, eq=False)
class EncodedStream:
    """A channel in another encoding than ``t2r.array/v1`` (Foxglove's protobuf schemas: camera images), its
    messages kept as stored and decoded on demand (`decode`)."""

    topic: str
    encoding: str
    """The channel's message encoding (``protobuf``)."""
    schema_name: str
    """``foxglove.CompressedImage``, ..."""
    schema_data: bytes = field(repr=False)
    t_host: np.ndarray = field(repr=False)
    """(N,) float64 [s], MCAP ``log_time``."""
    t_device: np.ndarray = field(repr=False)
    """(N,) float64 [s], MCAP ``publish_time``; NaN where it equals ``log_time`` (the device sent no time)."""
    payloads: tuple[bytes, ...] = field(repr=False)
    meta: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.payloads)

    @property
    def t(self) -> np.ndarray:
        """(N,) [s] the best clock (`best_clock`)."""
        return best_clock(self.t_device, self.t_host)

    def decode(self, i: int):
        """Message ``i`` decoded with the channel's schema (a protobuf message)."""
        from t2r_toolkit.demo.foxglove import ENCODING, decoder

        if self.encoding != ENCODING:
            raise DemoError(f"{self.topic}: messages in encoding {self.encoding!r}; only {ENCODING!r} decodes here")
        return decoder(self.schema_name, self.schema_data)(self.payloads[i])


@dataclass(frozen=True, eq=False)
class Demo:
    """A demonstration in memory: streams by topic, metadata (JSON values) and attachments (bytes)."""

    streams: dict[str, Stream]
    metadata: dict[str, Any] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    path: Path | None = None
    complete: bool = True
    """False when the file had no footer (crash) and was read up to its last complete chunk."""
    damaged: tuple[tuple[int, int], ...] = ()
    """(first byte, end byte) of each stretch skipped as damaged (a chunk with a flipped byte: that chunk)."""
    lost: int | None = 0
    """Messages the file holds but could not be read (in damaged stretches); None when the file does not say how
    many it holds (no footer)."""
    encoded: dict[str, EncodedStream] = field(default_factory=dict)
    """Channels in other encodings (camera images in Foxglove's schemas: `t2r_toolkit.demo.images`), by topic."""

    def __getitem__(self, topic: str) -> Stream:
        try:
            return self.streams[topic]
        except KeyError:
            raise DemoError(f"{self.path or 'demo'}: no stream {topic!r}; streams: "
                            f"{', '.join(self.streams) or '(none)'}") from None

    def __contains__(self, topic: str) -> bool:
        return topic in self.streams

    @property
    def topics(self) -> list[str]:
        return list(self.streams)

    @property
    def t0(self) -> float:
        """Earliest sample time over all streams [s] (NaN when empty)."""
        starts = [float(np.min(s.t)) for s in self.streams.values() if len(s)]
        return min(starts) if starts else math.nan

    @property
    def t1(self) -> float:
        ends = [float(np.max(s.t)) for s in self.streams.values() if len(s)]
        return max(ends) if ends else math.nan

    @property
    def duration(self) -> float:
        """Span from the first to the last sample of any stream [s]; 0 when empty."""
        return 0.0 if not self.streams else self.t1 - self.t0

    def rate(self, stream: str) -> float:
        """Median message rate of ``stream`` [Hz] (NaN with fewer than two messages)."""
        dt = np.diff(np.sort(self[stream].t))
        dt = dt[dt > 0]
        return float(1.0 / np.median(dt)) if len(dt) else math.nan

    def gaps(self, stream: str, factor: float = 3.0) -> np.ndarray:
        """(K, 2) [s]: start and end of every interval longer than ``factor`` median periods."""
        t = np.sort(self[stream].t)
        dt = np.diff(t)
        if len(dt) == 0:
            return np.zeros((0, 2))
        idx = np.nonzero(dt > factor * np.median(dt))[0]
        return np.stack([t[idx], t[idx + 1]], axis=1)

    def resample(self, rate_hz: float, *, t0: float | None = None, t1: float | None = None) -> Demo:
        """Every stream on one clock ``t0 + k / rate_hz`` up to ``t1``, with ``valid`` masks.

        Defaults: the span common to all streams, so nothing is outside any stream. Poses (se3)
        are interpolated with linear position and slerp on the quaternion (sign-continuous), so3
        quaternions by slerp, floats linearly, integer/bool streams (taxels, contacts) by zero-order
        hold of the previous sample. Nothing is extrapolated: outside a stream's own first..last
        sample, float values are NaN, integer/bool values 0, and ``valid`` is False.
        """
        if rate_hz <= 0:
            raise DemoError(f"resample rate must be positive, got {rate_hz}")
        spans = [(float(np.min(s.t)), float(np.max(s.t))) for s in self.streams.values() if len(s)]
        if not spans:
            return self
        t0 = max(a for a, _ in spans) if t0 is None else float(t0)
        t1 = min(b for _, b in spans) if t1 is None else float(t1)
        n = math.floor((t1 - t0) * rate_hz + 1e-9) + 1 if t1 >= t0 else 0
        grid = t0 + np.arange(n) / rate_hz
        streams = {topic: _resample_stream(s, grid) for topic, s in self.streams.items() if len(s)}
        return replace(self, streams=streams, metadata={**self.metadata, "resampled_hz": rate_hz})


def _resample_stream(s: Stream, grid: np.ndarray) -> Stream:
    order = np.argsort(s.t, kind="stable")
    t, data = s.t[order], s.data[order]
    valid = (grid >= t[0]) & (grid <= t[-1])
    if s.interp == "hold" or len(t) == 1:
        idx = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
        out = data[idx].copy()
    else:
        i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 2)
        dt = t[i + 1] - t[i]
        alpha = np.where(dt > 0, (grid - t[i]) / np.where(dt > 0, dt, 1.0), 0.0)
        flat = data.reshape(len(t), -1).astype(np.float64)
        if s.interp == "se3":
            quats = continuous_quats(flat[:, 3:7])
            pos = flat[i, :3] + alpha[:, None] * (flat[i + 1, :3] - flat[i, :3])
            out = np.concatenate([pos, slerp(quats[i], quats[i + 1], alpha)], axis=1)
        elif s.interp == "so3":
            quats = continuous_quats(flat)
            out = slerp(quats[i], quats[i + 1], alpha)
        else:
            out = flat[i] + alpha[:, None] * (flat[i + 1] - flat[i])
        out = out.reshape((len(grid),) + data.shape[1:])
    if s.data.dtype.kind in "fc":
        out = out.astype(s.data.dtype, copy=False)
        out[~valid] = np.nan
    else:
        out[~valid] = 0
    nan = np.full(len(grid), np.nan)
    return Stream(s.topic, grid.copy(), grid.copy(), nan, out, dict(s.meta), valid)


# ------------------------------------------------------------------------------------------------

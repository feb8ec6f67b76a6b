"""Line-based serial robot sensors: TwinTac fingertips and FSRs.

``twintac:/dev/ttyUSB0`` reads TwinTac fingertip sensors: one ASCII line per frame, whitespace-separated
numbers (8 channels unless ``channels=``), 115200 baud. ``fsr:/dev/ttyACM0`` reads FSRs on an Arduino: one
CSV line per sample of 10-bit integers 0-1023 (the channel count is the first one two good lines agree on,
unless ``channels=`` pins it). Both yield `ChannelsFrame` in native units.

Line convention (both): a line may start with a device timestamp token ``t=SECONDS`` (``t=12.345 10 20 ...``
or ``t=12.345,10,20,...``); it becomes ``t_device`` (then `Driver.accept` drops non-increasing ones), else
``t_device`` is NaN. Blank lines are skipped silently. Everything before the first newline after the port
opens is discarded: it is usually the tail of a line the device was already sending.

Options: those of every serial driver (`t2r_toolkit.sensors.serial`), plus ``channels``.
"""

from __future__ import annotations

import logging
import math
from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np

from t2r_toolkit.sensors.serial import PtyEmulator, SerialDriver
from t2r_toolkit.types import ChannelsFrame, Frame

log = logging.getLogger(__name__)


class BadLine(ValueError):
    """A malformed line; its message is the reason counted in ``stats.errors``."""


class LineDriver(SerialDriver):
    """One text line per frame -> `ChannelsFrame`; subclasses say how the values are written (`_values`)."""

    separator: ClassVar[str | None]
    """Between values: None = any whitespace, "," = CSV."""
    MAX_LINE: ClassVar[int] = 4096
    """[bytes] a longer line is counted corrupt and skipped (a device sending binary noise)."""
    OPTIONS: ClassVar[dict[str, type]] = {**SerialDriver.OPTIONS, "channels": int}

    def __init__(self, target: str, **options: Any):
        super().__init__(target, **options)
        self.channels: int | None = self.settings.get("channels")

    def _reset(self) -> None:
        self._partial = bytearray()
        self._skip = True  # discard up to the first newline after opening

    @abstractmethod
    def _values(self, tokens: list[str]) -> np.ndarray:
        """(channels,) float from the value tokens of one line; raise `BadLine` with the reason."""

    def _decode(self, data: bytes, t_host: float) -> list[Frame]:
        self._partial += data
        *lines, rest = self._partial.split(b"\n")
        self._partial = rest
        if len(rest) > self.MAX_LINE:
            self.stats.count("line too long", "corrupt")
            self._partial, self._skip = bytearray(), True
        frames: list[Frame] = []
        for raw in lines:
            if self._skip:
                self._skip = False
                continue
            frame = self._parse(raw, t_host)
            if frame is not None:
                frames += self._emit(frame)
        return frames

    def _emit(self, frame: ChannelsFrame) -> list[ChannelsFrame]:
        """The frames a well-formed line releases (a subclass may hold some back)."""
        return [frame]

    def _parse(self, raw: bytes, t_host: float) -> ChannelsFrame | None:
        try:
            text = raw.decode("ascii").strip()
            if not text:
                return None
            tokens = [t.strip() for t in text.split(self.separator)]
            t_device = math.nan
            if tokens[0].startswith("t="):
                t_device = _timestamp(tokens.pop(0)[2:])
            values = self._values(tokens)
        except UnicodeDecodeError:
            self.stats.count("non-ASCII line", "corrupt")
            return None
        except BadLine as exc:
            self.stats.count(str(exc), "corrupt")
            log.debug("%s: %s: %r", self.uri, exc, raw)
            return None
        return ChannelsFrame(t_device=t_device, t_host=t_host, channels=values)


def _timestamp(text: str) -> float:
    try:
        t = float(text)
    except ValueError:
        raise BadLine("bad timestamp") from None
    if not math.isfinite(t):
        raise BadLine("bad timestamp")
    return t


class TwinTacDriver(LineDriver):
    """``twintac:/dev/ttyUSB0``: TwinTac fingertips, whitespace-separated numbers, ``channels`` (8) per line."""

    scheme = "twintac"
    kind = "robot_tactile"
    emulator = "t2r_toolkit.sensors.lines:TwinTacEmulator"
    default_baud = 115200
    separator = None
    DEFAULTS: ClassVar[dict[str, Any]] = {**SerialDriver.DEFAULTS, "channels": 8}

    def _values(self, tokens: list[str]) -> np.ndarray:
        if len(tokens) != self.channels:
            raise BadLine("wrong channel count")
        try:
            values = np.array([float(t) for t in tokens])
        except ValueError:
            raise BadLine("non-numeric value") from None
        if not np.isfinite(values).all():
            raise BadLine("non-finite value")
        return values


class FsrDriver(LineDriver):
    """``fsr:/dev/ttyACM0``: FSRs on an Arduino, CSV of 10-bit integers 0-1023 (native units)."""

    scheme = "fsr"
    kind = "robot_tactile"
    emulator = "t2r_toolkit.sensors.lines:FsrEmulator"
    default_baud = 115200
    separator = ","
    FULL_SCALE: ClassVar[int] = 1023
    SETTLE_LINES: ClassVar[int] = 8
    """Good lines held back at most while the channel count is not settled."""

    def _reset(self) -> None:
        super()._reset()
        self.channels = self.settings.get("channels")
        self._held: list[ChannelsFrame] = []

    def _values(self, tokens: list[str]) -> np.ndarray:
        try:
            ints = [int(t) for t in tokens]
        except ValueError:
            raise BadLine("non-integer value") from None
        if any(v < 0 or v > self.FULL_SCALE for v in ints):
            raise BadLine("value out of range")
        if self.channels is not None and len(ints) != self.channels:
            raise BadLine("wrong channel count")
        return np.array(ints, dtype=float)

    def _emit(self, frame: ChannelsFrame) -> list[ChannelsFrame]:
        """Without ``channels=``, the count is the first one two good lines agree on.

        Until then lines are held back (at most `SETTLE_LINES`); when two agree, the held lines with that
        count are released in order and the others count as "wrong channel count", so one corrupt line at
        the start cannot impose its count on the stream.
        """
        if self.channels is not None:
            return [frame]
        self._held.append(frame)
        n = len(frame.channels)
        if sum(len(f.channels) == n for f in self._held) < 2:
            if len(self._held) > self.SETTLE_LINES:
                self._held.pop(0)
                self.stats.count("wrong channel count", "corrupt")
            return []
        self.channels = n
        log.info("%s: %d channels (from the first good lines)", self.uri, n)
        keep = [f for f in self._held if len(f.channels) == n]
        for _ in range(len(self._held) - len(keep)):
            self.stats.count("wrong channel count", "corrupt")
        self._held = []
        return keep


# -- line emulators ---------------------------------------------------------------------------------
class LineEmulator(PtyEmulator):
    """Writes `line(k)` + CRLF per sample (as Arduino ``println`` does).

    Options: ``channels``; ``bad_line_every=N`` replaces every N-th line by a malformed one (cycling
    through the kinds of `_bad_line`); ``timestamps=True`` prefixes ``t=SECONDS`` (k / rate).
    """

    OPTIONS: ClassVar[tuple[str, ...]] = ("channels", "bad_line_every", "timestamps")
    default_channels: ClassVar[int]
    separator: ClassVar[str]

    def __init__(self, **kw: Any):
        super().__init__(**kw)
        self.channels = int(self.options.get("channels", self.default_channels))
        self.bad_line_every = int(self.options.get("bad_line_every", 0))
        self.timestamps = str(self.options.get("timestamps", False)).lower() in ("1", "true", "yes")
        self.bad_sent = 0
        self._rng = np.random.default_rng(self.seed)
        self._baseline = self._rng.uniform(0.3, 1.0, self.channels)

    @abstractmethod
    def sample(self, k: int) -> np.ndarray:
        """(channels,) float, the values of sample k, exactly as the driver must decode them."""

    @abstractmethod
    def _format(self, values: np.ndarray) -> list[str]: ...

    @abstractmethod
    def _bad_line(self, n: int, good: list[str]) -> list[str]:
        """The n-th malformed line made from a good one's tokens."""

    def t_device(self, k: int) -> float:
        """[s] the timestamp sent with sample k (``timestamps=True``)."""
        return float(f"{k / (self.rate or self.default_rate):.6f}")

    def is_bad(self, k: int) -> bool:
        """Whether line k is a malformed one (``bad_line_every``)."""
        return bool(self.bad_line_every) and (k + 1) % self.bad_line_every == 0

    def line(self, k: int) -> str:
        """The text of line k, without the line end."""
        tokens = self._format(self.sample(k))
        if self.is_bad(k):
            tokens = self._bad_line((k + 1) // self.bad_line_every - 1, tokens)
        if self.timestamps:
            tokens = [f"t={self.t_device(k):.6f}", *tokens]
        return self.separator.join(tokens)

    def _chunk(self, k: int) -> bytes:
        if self.is_bad(k):
            self.bad_sent += 1
        else:
            self.sent.append(k)
        return (self.line(k) + "\r\n").encode("ascii")


def _press(k: int, rate: float, channel: int, period: float = 2.0) -> float:
    """0..1: channel ``channel`` pressed for the middle third of its own ``period`` [s], smoothly."""
    phase = ((k / rate) / period + 0.17 * channel) % 1.0
    return float(np.sin(np.pi * min(max((phase - 1 / 3) * 3, 0.0), 1.0)) ** 2)


class TwinTacEmulator(LineEmulator):
    """TwinTac stand-in: 8 channels of ~1000-2000 baseline, +0..400 while a fingertip presses, 0.1 resolution."""

    default_channels = 8
    separator = " "

    def sample(self, k: int) -> np.ndarray:
        noise = np.random.default_rng((self.seed, k)).integers(-20, 21, self.channels)
        press = np.array([_press(k, 100.0, c) for c in range(self.channels)])
        tenths = np.round(10_000 + 10_000 * self._baseline + 4000 * press).astype(int) + noise
        return tenths / 10.0

    def _format(self, values: np.ndarray) -> list[str]:
        return [f"{v:.1f}" for v in values]

    def _bad_line(self, n: int, good: list[str]) -> list[str]:
        kind = n % 3
        if kind == 0:
            return good[:-1]                       # wrong channel count
        if kind == 1:
            return [*good[:2], "x1.5", *good[3:]]  # non-numeric
        return [*good[:-1], "nan"]                 # non-finite


class FsrEmulator(LineEmulator):
    """FSR stand-in: 4 channels (the palm regions) of 10-bit readings, ~10 unloaded, up to ~900 pressed."""

    default_channels = 4
    separator = ","

    def sample(self, k: int) -> np.ndarray:
        noise = np.random.default_rng((self.seed, k)).integers(0, 4, self.channels)
        press = np.array([_press(k, 100.0, c, period=3.0) for c in range(self.channels)])
        return np.clip(np.round(5 + 900 * press * self._baseline) + noise, 0, 1023).astype(float)

    def _format(self, values: np.ndarray) -> list[str]:
        return [str(int(v)) for v in values]

    def _bad_line(self, n: int, good: list[str]) -> list[str]:
        kind = n % 3
        if kind == 0:
            return [*good, "7"]                    # wrong channel count
        if kind == 1:
            return ["12.5", *good[1:]]             # non-integer
        return [*good[:-1], "1500"]                # out of range

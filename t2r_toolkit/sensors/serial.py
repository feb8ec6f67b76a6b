"""Serial devices: the shared serial-port driver and pseudo-terminal emulator.

`SerialDriver` reads whatever bytes arrived and hands them to a subclass's decoder (the Juqiao glove's
packet parser, the TwinTac/FSR line parser); `PtyEmulator` streams what a device would send through a
pseudo-terminal, so tests and people without hardware use the real serial path.

Options of every serial driver, as keyword arguments or in the target's query string
(``fsr:/dev/ttyACM0?baud=9600&channels=4``): ``baud``, ``read_timeout`` [s] (how long one port read waits,
default 0.05; `read` timeouts are honoured to this granularity), plus the driver's own.
"""

from __future__ import annotations

import fcntl
import logging
import os
import select
import struct
import termios
import threading
import time
from abc import abstractmethod
from collections import deque
from typing import Any, ClassVar

from t2r_toolkit.sensors.base import DeviceGone, Driver, Emulator, SensorError, split_query
from t2r_toolkit.types import Frame

log = logging.getLogger(__name__)


class SerialDriver(Driver):
    """A driver on a serial port (pyserial): reads whatever bytes arrived and `_decode`s them into frames.

    A port that cannot be opened is a `SensorError`; a port that fails or reaches end of file while
    reading (unplugged USB, closed pty) raises `DeviceGone` after every frame already decoded was returned.
    ``t_host`` is `time.time()` when the chunk that completed a frame was read.
    """

    default_baud: ClassVar[int]
    OPTIONS: ClassVar[dict[str, type]] = {"baud": int, "read_timeout": float}
    """Option name -> type; a subclass adds its own with ``{**SerialDriver.OPTIONS, ...}``."""
    DEFAULTS: ClassVar[dict[str, Any]] = {"read_timeout": 0.05}

    def __init__(self, target: str, **options: Any):
        super().__init__(target, **options)
        self.path, query = split_query(target)
        self.settings = self._check_options({**query, **options})
        self.baud: int = self.settings.get("baud", self.default_baud)
        self.read_timeout: float = self.settings["read_timeout"]
        self._port: Any = None
        self._frames: deque[Frame] = deque()
        self._gone: str | None = None

    def _check_options(self, given: dict[str, Any]) -> dict[str, Any]:
        settings = dict(self.DEFAULTS)
        for key, value in given.items():
            kind = self.OPTIONS.get(key)
            if kind is None:
                valid = ", ".join(sorted(self.OPTIONS))
                raise SensorError(f"{self.scheme}: unknown option {key!r}; valid options: {valid}")
            try:
                if isinstance(value, bool):
                    raise TypeError(value)
                settings[key] = kind(value)
            except (TypeError, ValueError):
                raise SensorError(f"{self.scheme}: option {key}={value!r} is not a valid {kind.__name__}") from None
            if settings[key] <= 0:
                raise SensorError(f"{self.scheme}: option {key}={value!r} must be positive")
        return settings

    @abstractmethod
    def _decode(self, data: bytes, t_host: float) -> list[Frame]:
        """The frames completed by ``data`` (the bytes after the previous call)."""

    def _reset(self) -> None:
        """Forget any partial input (called on every open)."""

    def _open_device(self) -> None:
        import serial

        try:
            self._port = serial.Serial(self.path, baudrate=self.baud, timeout=self.read_timeout)
        except (serial.SerialException, OSError, ValueError) as exc:
            why = os.strerror(exc.errno) if getattr(exc, "errno", None) else str(exc)
            raise SensorError(f"{self.uri}: cannot open serial port {self.path!r}: {why}") from None
        self._frames.clear()
        self._gone = None
        self._reset()

    def _close_device(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except OSError as exc:  # a vanished device may fail to close; nothing is lost by ignoring it
                log.debug("%s: close: %s", self.uri, exc)

    def _read_chunk(self) -> bytes:
        """The bytes available now, waiting up to ``read_timeout`` for the first; b"" on timeout or when gone."""
        import serial

        data = b""
        try:
            data = self._port.read(self._port.in_waiting or 1)
            more = self._port.in_waiting if data else 0
            if more:
                data += self._port.read(more)
        except (serial.SerialException, OSError) as exc:
            self._gone = f"serial read failed: {exc}"
        return data

    def _read(self, timeout: float | None) -> Frame | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._frames:
            if self._gone is not None:
                raise DeviceGone(self._gone)
            data = self._read_chunk()
            if data:
                self.stats.bytes += len(data)
                self._frames.extend(self._decode(data, time.time()))
            if not self._frames and deadline is not None and time.monotonic() >= deadline:
                return None
        return self._frames.popleft()


# -- shared: an emulator behind a pseudo-terminal ---------------------------------------------------
class PtyEmulator(Emulator):
    """Streams what `_chunk(k)` returns for k = 0, 1, ... through a pseudo-terminal at ``rate`` [Hz].

    ``rate=0`` streams as fast as the reader takes it; at most `BACKLOG` bytes wait unread. ``frames=N``
    stops after N samples; `wait` returns once they are sent and the reader has taken every byte (or
    2 s passed without a reader). `stop` closes the pty: an open driver sees the device vanish.
    ``sent`` lists the k of every sample sent intact, in order (`sample(k)` regenerates it).
    Options are checked against ``OPTIONS``.
    """

    transport = "pty"
    default_rate: ClassVar[float] = 100.0
    OPTIONS: ClassVar[tuple[str, ...]] = ()
    DRAIN_TIMEOUT: ClassVar[float] = 2.0
    """[s] how long a finished emulator waits for a reader to take the last bytes."""
    MAX_LAG: ClassVar[float] = 1.0
    """[s] a stall of the emulator thread shorter than this (a busy machine) is caught up, keeping the mean rate;
    after a longer one, or after waiting for the reader (`BACKLOG`), the schedule restarts."""
    BACKLOG: ClassVar[int] = 2048
    """[bytes] unread bytes after which the emulator waits for the reader, as a device's small FIFO would
    overflow: a driver that opens late (opening flushes the input) finds the stream, not a stale backlog."""

    def __init__(self, **kw: Any):
        super().__init__(**kw)
        unknown = sorted(set(self.options) - set(self.OPTIONS))
        if unknown:
            raise SensorError(f"{type(self).__name__}: unknown option(s) {', '.join(unknown)}; "
                              f"valid options: {', '.join(self.OPTIONS) or '(none)'}")
        if self.source is not None:
            raise SensorError(f"{type(self).__name__}: replaying a recording (source/--from) is not supported yet")
        self.rate = self.default_rate if self.rate is None else float(self.rate)
        self.sent: list[int] = []
        self.address: str | None = None
        self._done = threading.Event()
        self._fds: tuple[int, int] | None = None

    @abstractmethod
    def _chunk(self, k: int) -> bytes:
        """The bytes the device sends for sample k, faults included; appends k to ``sent`` if it is intact."""

    def start(self) -> str:
        path = self._open_pty()
        self._done.clear()
        self._start_thread(self._run)
        return path

    def wait(self, timeout: float | None = 10.0) -> bool:
        """True once a ``frames=N`` emulator has sent everything and the reader took it; False on timeout."""
        return self._done.wait(timeout)

    def stop(self) -> None:
        self._stop_thread()
        self._close_pty()

    def _run(self) -> None:
        period = 1.0 / self.rate if self.rate > 0 else 0.0
        next_t = time.monotonic()
        k = 0
        while not self._stop.is_set() and (self.frames is None or k < self.frames):
            if self._unread() > self.BACKLOG:
                while self._unread() > self.BACKLOG and not self._stop.wait(0.002):
                    pass
                next_t = time.monotonic()  # the reader was away: resume at the rate, no burst
            if not self._write(self._chunk(k)):
                return
            k += 1
            if period:
                next_t += period
                delay = next_t - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                elif delay < -self.MAX_LAG:
                    next_t = time.monotonic()
        self._drain()
        self._done.set()

    def _write(self, data: bytes) -> bool:
        master = self._fds[0]
        view = memoryview(data)
        while view:
            if self._stop.is_set():
                return False
            try:
                if not select.select([], [master], [], 0.05)[1]:
                    continue
                view = view[os.write(master, view):]
            except BlockingIOError:
                continue
            except OSError as exc:
                log.debug("%s: write: %s", type(self).__name__, exc)
                return False
        return True

    def _unread(self) -> int:
        """Bytes written but not yet read by the driver (FIONREAD on our slave fd)."""
        return struct.unpack("i", fcntl.ioctl(self._fds[1], termios.FIONREAD, b"\0\0\0\0"))[0]

    def _drain(self) -> None:
        deadline = time.monotonic() + self.DRAIN_TIMEOUT
        empty = 0
        while empty < 2 and time.monotonic() < deadline and not self._stop.wait(0.01):
            empty = empty + 1 if self._unread() == 0 else 0


# -- line-based drivers -----------------------------------------------------------------------------

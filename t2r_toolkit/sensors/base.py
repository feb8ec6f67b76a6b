"""The driver protocol: every sensor source is opened from a URI and yields timestamped frames.

    with open_driver("juqiao:/dev/ttyACM0") as glove:
        for frame in glove:          # TaxelFrame, ...
            ...
        print(glove.stats)

``read(timeout)`` returns the next frame or None on timeout; iteration ends when the
source ends (end of a file, device gone). Bad input is counted in ``stats`` and
logged, never raised; frames already received are never lost.

A frame whose device time (or frame id) does not move forward is dropped, unless it starts a run of
`ANCHOR_FRAMES` frames that move forward among themselves: then the device has jumped (a tracker
restart, a clock reset, one wild value before) and the driver follows it from there, with a warning
and one count in ``stats.reanchors`` (`ForwardOrder`).
"""

from __future__ import annotations

import importlib
import logging
import math
from abc import ABC, abstractmethod
from collections.abc import Iterator
from typing import Any, ClassVar

from t2r_toolkit.errors import T2RError
from t2r_toolkit.types import DriverStats, Frame

log = logging.getLogger(__name__)


LOOPBACK = "127.0.0.1"
"""Where servers and emulators listen unless told otherwise."""
ANCHOR_FRAMES = 3
"""Consecutive frames, moving forward among themselves but behind the last accepted one, after which a
stream is re-anchored on them (at 30 Hz: 0.1 s, of which the first two frames are dropped)."""


class SensorError(T2RError):
    """A source cannot be opened (no such port, bad URI, unreachable endpoint)."""


class DeviceGone(SensorError):
    """The device disappeared while reading; raised by `read`, ends iteration."""


class Driver(ABC):
    """Base of all sensor drivers. Subclasses set ``scheme`` and ``kind`` and implement the four methods."""

    scheme: ClassVar[str]
    """URI scheme, e.g. ``juqiao``."""
    kind: ClassVar[str]
    """What it measures: ``glove``, ``hand_motion``, ``object_pose``, ``robot_tactile``, ``robot_joints`` or ``demo``."""
    emulator: ClassVar[str | None] = None
    """``module:Class`` of the emulator for this device (``t2r sensors emulate``), if any."""

    def __init__(self, target: str, **options: Any):
        self.target = target
        self.options = options
        self.stats = DriverStats()
        self._orders: dict[tuple[str, str], ForwardOrder] = {}
        self._open = False

    @property
    def uri(self) -> str:
        return f"{self.scheme}:{self.target}"

    @abstractmethod
    def _open_device(self) -> None: ...

    @abstractmethod
    def _close_device(self) -> None: ...

    @abstractmethod
    def _read(self, timeout: float | None) -> Frame | None:
        """The next decoded frame, or None on timeout; raise `DeviceGone` or `StopIteration` at the end."""

    def open(self) -> Driver:
        if not self._open:
            self._open_device()
            self._open = True
        return self

    def close(self) -> None:
        if self._open:
            self._open = False
            self._close_device()

    def __enter__(self) -> Driver:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self, timeout: float | None = None) -> Frame | None:
        """The next frame whose timestamp moves forward; None on timeout."""
        while True:
            frame = self._read(timeout)
            if frame is None:
                return None
            if self.accept(frame):
                self.stats.frames += 1
                return frame

    def __iter__(self) -> Iterator[Frame]:
        while True:
            try:
                frame = self.read(timeout=None)
            except StopIteration:
                return
            except DeviceGone as exc:
                self.stats.count(f"device gone: {exc}")
                log.warning("%s: %s", self.uri, exc)
                return
            if frame is not None:
                yield frame

    def accept(self, frame: Frame, stream: str = "") -> bool:
        """Drop a frame whose device time does not move forward (counted as duplicate or out of order)."""
        return self.in_order(frame.t_device, "device clock", stream)

    def reset_order(self) -> None:
        """Forget the last frame ids and device times (a source that starts a new session on purpose)."""
        self._orders.clear()

    def in_order(self, value: float, what: str, stream: str = "") -> bool:
        """Whether ``value`` (a frame id or device time; NaN: none) of ``stream`` moves forward; counts and
        logs the duplicates, the frames out of order and the re-anchoring after a jump (see `ForwardOrder`)."""
        if math.isnan(value):
            return True
        order = self._orders.get((what, stream))
        if order is None:
            order = self._orders[(what, stream)] = ForwardOrder()
        verdict = order.check(value)
        if verdict == "forward":
            return True
        if verdict == "reanchored":
            self.stats.count(f"{what} jumped back: re-anchored", "reanchors")
            log.warning("%s%s: the %s jumped back from %.9g to %.9g (a device restart?); following it again after "
                        "%d frames in order", self.uri, f" {stream}" if stream else "", what, order.jumped_from,
                        value, order.anchor)
            return True
        same = verdict == "duplicate"
        self.stats.count(f"duplicated {what}" if same else f"{what} out of order",
                         "duplicates" if same else "out_of_order")
        return False


class ForwardOrder:
    """Keeps one counter of a stream (a frame id, a device clock) moving forward, and follows it after a jump.

    `check` says ``"forward"`` for a value past the last accepted one, ``"duplicate"`` for the same value and
    ``"behind"`` for an earlier one (the frame is dropped), except that ``anchor`` consecutive earlier values
    that move forward among themselves re-anchor the counter on the last of them (``"reanchored"``: that frame
    is accepted, the ``anchor - 1`` before it were dropped). A single stale or repeated frame is still dropped.
    """

    def __init__(self, anchor: int = ANCHOR_FRAMES):
        self.anchor = int(anchor)
        self.last = -math.inf
        self.jumped_from = math.nan
        """The value the counter was at before the latest re-anchoring."""
        self._run: list[float] = []

    def check(self, value: float) -> str:
        if value > self.last:
            self.last = value
            self._run.clear()
            return "forward"
        if value == self.last:
            return "duplicate"
        if self._run and value <= self._run[-1]:
            self._run.clear()
        self._run.append(value)
        if len(self._run) < self.anchor:
            return "behind"
        self.jumped_from, self.last = self.last, value
        self._run.clear()
        return "reanchored"


def parse_uri(uri: str) -> tuple[str, str]:
    """``"juqiao:/dev/ttyACM0"`` -> ``("juqiao", "/dev/ttyACM0")`` (the target keeps any ``?query``)."""
    scheme, sep, target = uri.partition(":")
    if not sep or not scheme:
        raise SensorError(f"source {uri!r} is not a URI; expected SCHEME:TARGET, e.g. juqiao:/dev/ttyACM0")
    return scheme, target


def split_query(target: str) -> tuple[str, dict[str, Any]]:
    """Driver options ride on the URI: ``"/d/ob_in_cam?rate=15&follow=true"`` -> ``("/d/ob_in_cam",
    {"rate": 15, "follow": True})``. Values are JSON where they parse (numbers, true/false), else strings."""
    import json
    from urllib.parse import parse_qsl

    path, sep, query = target.partition("?")
    options: dict[str, Any] = {}
    if not sep:
        return path, options
    for item in filter(None, query.split("&")):
        if "=" not in item:
            raise SensorError(f"option {item!r} in {target!r} is not KEY=VALUE")
    for key, value in parse_qsl(query, keep_blank_values=True):
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return path, options


def truthy(value: Any) -> bool:
    """A boolean driver option: ``True``, or a string such as ``"true"``, ``"1"``, ``"yes"``, ``"on"``."""
    if isinstance(value, str):
        return value.strip().lower() in ("1", "true", "yes", "on")
    return bool(value)


def resolve(factory: Any) -> Any:
    """Drivers may register lazily as ``"module:Class"`` so that listing them imports nothing heavy."""
    if isinstance(factory, str):
        module, _, attr = factory.partition(":")
        return getattr(importlib.import_module(module), attr)
    return factory


def open_driver(uri: str, **options: Any) -> Driver:
    """Create (not yet open) the driver for ``uri`` from the registered sensor drivers.

    Options come from the URI's query (``fsr:/dev/ttyACM0?channels=4``) and from ``options`` (which win).
    """
    from t2r_toolkit.plugins import get_plugins

    scheme, target = parse_uri(uri)
    target, query = split_query(target)
    registry = get_plugins()["sensor_drivers"]
    factory = resolve(registry.get(scheme))
    return factory(target, **{**query, **options})


class Emulator(ABC):
    """A software stand-in for a device: streams what the real one would send over the real transport.

    ``start()`` begins streaming in a background thread and returns the address a driver
    opens (a pseudo-terminal path, ``tcp://127.0.0.1:PORT``, a folder); ``stop()`` ends it.
    Used by the tests and by ``t2r sensors emulate NAME``.
    """

    transport: ClassVar[str]
    """``pty``, ``zmq`` or ``dir``."""

    def __init__(self, *, rate: float | None = None, source: str | None = None, seed: int = 0,
                 frames: int | None = None, **options: Any):
        import threading

        self.rate = rate
        self.source = source
        self.seed = seed
        self.frames = frames
        self.options = options
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @abstractmethod
    def start(self) -> str: ...

    @abstractmethod
    def stop(self) -> None: ...

    def _start_thread(self, run, *args: Any) -> None:
        """Stream from ``run(*args)`` in a daemon thread; ``run`` should return once ``self._stop`` is set."""
        import threading

        self._stop.clear()
        self._thread = threading.Thread(target=run, args=args, name=type(self).__name__, daemon=True)
        self._thread.start()

    def _stop_thread(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout)
            self._thread = None

    def _open_pty(self) -> str:
        """A pseudo-terminal for a serial device: ``self._fds`` (master, non-blocking; slave), ``self.address``."""
        import os

        master, slave, path = open_pty()
        os.set_blocking(master, False)
        self._fds, self.address = (master, slave), path
        return path

    def _close_pty(self) -> None:
        import os

        if getattr(self, "_fds", None) is not None:
            for fd in self._fds:
                os.close(fd)
            self._fds = None

    def wait(self, timeout: float | None = 10.0) -> bool:
        """Block until a ``frames=N`` emulator has sent everything, or ``timeout`` [s]; True when done."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self._thread is None or not self._thread.is_alive()

    def __enter__(self) -> str:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class ZmqPushEmulator(Emulator):
    """An emulator that PUSHes messages from ``tcp://HOST:PORT``: options ``host`` (127.0.0.1; another address,
    or 0.0.0.0 for every interface, lets other machines connect) and ``port`` (0 picks a free one).

    Subclasses implement ``_run`` (started by `start`) and send with `_send`, which waits for a reader
    rather than dropping a message, and gives up only when the emulator stops.
    """

    transport = "zmq"

    def __init__(self, **kw: Any):
        super().__init__(**kw)
        self.host = str(self.options.get("host", LOOPBACK))
        self.port = int(self.options.get("port", 0))
        self._sock: Any = None

    @abstractmethod
    def _run(self) -> None: ...

    def start(self) -> str:
        """Bind and start streaming; the address a driver on this machine connects to (loopback for 0.0.0.0)."""
        import zmq

        self._sock = zmq.Context.instance().socket(zmq.PUSH)
        self._sock.setsockopt(zmq.LINGER, 1000)
        self._sock.setsockopt(zmq.SNDTIMEO, 100)
        host = f"[{self.host}]" if ":" in self.host else self.host
        if ":" in self.host:
            self._sock.setsockopt(zmq.IPV6, 1)
        try:
            if self.port:
                self._sock.bind(f"tcp://{host}:{self.port}")
            else:
                self.port = self._sock.bind_to_random_port(f"tcp://{host}")
        except zmq.ZMQError as exc:
            self._sock.close(linger=0)
            self._sock = None
            raise SensorError(f"{type(self).__name__}: cannot listen on {self.host}:{self.port or 'a free port'}: "
                              f"{exc}") from None
        self._start_thread(self._run)
        shown = {"0.0.0.0": LOOPBACK, "::": "[::1]", "*": LOOPBACK}.get(self.host, host)
        return f"tcp://{shown}:{self.port}"

    @property
    def endpoint(self) -> str | None:
        """What ZMQ bound, e.g. ``tcp://0.0.0.0:5555`` (None before `start`)."""
        import zmq

        return None if self._sock is None else self._sock.getsockopt_string(zmq.LAST_ENDPOINT)

    def _send(self, payload: bytes | str) -> bool:
        """Send one message (text goes as ASCII); False when the emulator stopped before a reader took it."""
        import zmq

        if isinstance(payload, str):
            payload = payload.encode("ascii")
        while not self._stop.is_set():
            try:
                self._sock.send(payload)
                return True
            except zmq.Again:
                continue
        return False

    def stop(self) -> None:
        self._stop_thread()
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def open_pty() -> tuple[int, int, str]:
    """A raw pseudo-terminal pair: (master fd the emulator writes to, slave fd, slave path a driver opens).

    The emulator keeps the slave fd open until it stops, so the device node survives
    between a driver's close and the next open; closing the master makes the "device" vanish.
    """
    import os
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)

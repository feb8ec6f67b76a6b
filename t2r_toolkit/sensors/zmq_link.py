"""The ZMQ end of the network drivers (``pose:``, ``manus:``): one PULL or SUB socket with a message-size cap.

`ZmqReceiver` connects (or binds) its socket with ``zmq.MAXMSGSIZE`` set to ``max_message`` bytes
(`MAX_MESSAGE` by default: a pose message is under 1 kB, a two-hand MANUS line about 7 kB), so that one
oversized message costs nothing to receive (a 10 MB message used to take 4.5 s and 262 MB to parse).
ZMQ refuses such a message by dropping the connection it came on, and a socket that connected never
connects again after that protocol error: the receiver watches the socket's events and connects again,
counting one ``dropped`` under `DROPPED` (the same event follows a sender that went away; ZMQ does not say
which) and logging a warning. Messages the sender had queued on the dropped connection are lost with it.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from t2r_toolkit.sensors.base import DeviceGone, SensorError, truthy
from t2r_toolkit.types import DriverStats

log = logging.getLogger(__name__)

MAX_MESSAGE = 64 * 1024
"""[bytes] default cap on one message (driver option ``max_message``)."""
DROPPED = "connection dropped (a message over max_message bytes, or the sender went away)"
"""The `DriverStats.errors` reason of a dropped connection."""
POLL_S = 0.1
"""[s] longest single wait, so that an idle timeout and a stop are noticed."""


def socket_options(uri: str, options: dict[str, Any]) -> dict[str, Any]:
    """The receiver's keyword arguments from a driver's options (``socket``, ``bind``, ``conflate``,
    ``idle_timeout``, ``max_message``), checked."""
    kind = str(options.get("socket", "pull")).lower()
    if kind not in ("pull", "sub"):
        raise SensorError(f"{uri}: socket={kind!r}; expected pull or sub")
    idle = options.get("idle_timeout")
    try:
        max_message = int(options.get("max_message", MAX_MESSAGE))
        idle_timeout = None if idle is None else float(idle)
    except (TypeError, ValueError) as exc:
        raise SensorError(f"{uri}: {exc}") from None
    if max_message <= 0:
        raise SensorError(f"{uri}: max_message={max_message}; expected a positive number of bytes")
    return {"kind": kind, "bind": truthy(options.get("bind", False)),
            "conflate": truthy(options.get("conflate", False)), "idle_timeout": idle_timeout,
            "max_message": max_message}


class ZmqReceiver:
    """A PULL/SUB socket on ``target`` (``tcp://HOST:PORT``) that a driver reads with `recv`.

    ``bind`` False connects to the sender's bound socket (the usual case), True binds; ``conflate`` keeps
    only the newest message; ``idle_timeout`` [s] makes `recv` raise `DeviceGone` after that long without
    any message (None: wait forever). Problems are counted in ``stats``.
    """

    def __init__(self, target: str, uri: str, stats: DriverStats, *, kind: str = "pull", bind: bool = False,
                 conflate: bool = False, idle_timeout: float | None = None, max_message: int = MAX_MESSAGE):
        if not target.startswith(("tcp://", "ipc://", "inproc://")):
            raise SensorError(f"{uri}: target {target!r} is not a ZMQ endpoint; expected tcp://HOST:PORT")
        self.target, self.uri, self.stats = target, uri, stats
        self.kind, self.bind, self.conflate = kind, bind, conflate
        self.idle_timeout, self.max_message = idle_timeout, max_message
        self._sock: Any = None
        self._monitor: Any = None
        self._poller: Any = None
        self._last_rx = time.monotonic()

    def open(self) -> None:
        import zmq

        sock = zmq.Context.instance().socket(zmq.PULL if self.kind == "pull" else zmq.SUB)
        if self.kind == "sub":
            sock.setsockopt(zmq.SUBSCRIBE, b"")
        if self.conflate:
            sock.setsockopt(zmq.CONFLATE, 1)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.MAXMSGSIZE, self.max_message)
        self._monitor = sock.get_monitor_socket(zmq.EVENT_DISCONNECTED)
        try:
            sock.bind(self.target) if self.bind else sock.connect(self.target)
        except zmq.ZMQError as exc:
            self._sock = sock
            self.close()
            raise SensorError(f"{self.uri}: cannot {'bind' if self.bind else 'connect'} {self.target}: {exc}") from None
        self._sock = sock
        self._poller = zmq.Poller()
        self._poller.register(sock, zmq.POLLIN)
        self._poller.register(self._monitor, zmq.POLLIN)
        self._last_rx = time.monotonic()

    def close(self) -> None:
        sock, monitor, self._sock, self._monitor = self._sock, self._monitor, None, None
        if sock is not None:
            if monitor is not None:
                sock.disable_monitor()
            sock.close(linger=0)
        if monitor is not None:
            monitor.close(linger=0)

    def recv(self, deadline: float | None) -> bytes | None:
        """The next message before ``deadline`` (`time.monotonic`), None on timeout; `DeviceGone` after
        ``idle_timeout`` without any message."""
        while True:
            now = time.monotonic()
            wait = POLL_S if deadline is None else max(0.0, min(POLL_S, deadline - now))
            ready = dict(self._poller.poll(int(wait * 1000)))
            if self._monitor in ready:
                self._dropped()
            if self._sock in ready:
                self._last_rx = time.monotonic()
                return self._sock.recv(copy=True)
            if self.idle_timeout is not None and time.monotonic() - self._last_rx > self.idle_timeout:
                raise DeviceGone(f"no message for {self.idle_timeout:g} s")
            if deadline is not None and time.monotonic() >= deadline:
                return None

    def _dropped(self) -> None:
        """ZMQ dropped a connection: count it, and connect again (a protocol error would end a connect for good)."""
        import zmq.utils.monitor

        while self._monitor.poll(0):
            zmq.utils.monitor.recv_monitor_message(self._monitor)
            self.stats.count(DROPPED, "dropped")
            log.warning("%s: ZMQ dropped the connection: a message over %d bytes (option max_message), or the sender "
                        "went away%s", self.uri, self.max_message, "" if self.bind else "; connecting again")
            if not self.bind:
                self._sock.disconnect(self.target)
                self._sock.connect(self.target)

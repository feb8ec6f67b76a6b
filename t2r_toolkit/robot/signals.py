"""Stop cleanly on SIGINT, SIGTERM and SIGHUP: the signal becomes an exception that unwinds to the controller.

    with stop_on_signals():
        with HandController(robot, ...) as controller:   # its exit disables torque
            ...
    # a signal raised `Interrupted` through the `with` blocks; the CLI prints one line and exits 128 + signum

Only the first signal interrupts; later ones, and any that arrive inside `critical` (the torque-off itself),
are deferred, so cleanup is never cut short.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(BaseException):
    """A stop signal arrived (a BaseException, like KeyboardInterrupt, so that nothing swallows it)."""

    def __init__(self, signum: int):
        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(f"interrupted by {self.name}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class _State:
    installed = 0
    fired: int | None = None
    critical = 0
    pending: int | None = None


_state = _State()


def _handler(signum: int, frame: object) -> None:
    if _state.fired is not None:
        return  # already unwinding
    if _state.critical:
        _state.pending = signum
        return
    _state.fired = signum
    raise Interrupted(signum)


@contextmanager
def stop_on_signals(signals: tuple[int, ...] = SIGNALS) -> Iterator[None]:
    """Turn ``signals`` into `Interrupted` in the main thread while inside; the previous handlers come back after.
    Outside the main thread (where Python cannot install handlers) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _handler) for s in signals}
    _state.installed += 1
    if _state.installed == 1:
        _state.fired = _state.pending = None
    try:
        yield
    finally:
        _state.installed -= 1
        for s, h in previous.items():
            signal.signal(s, h)


@contextmanager
def critical() -> Iterator[None]:
    """Defer stop signals while inside (a torque-off must finish); one that arrived is raised on the way out."""
    _state.critical += 1
    try:
        yield
    finally:
        _state.critical -= 1
        if not _state.critical and _state.pending is not None and _state.fired is None:
            signum, _state.pending = _state.pending, None
            _state.fired = signum
            raise Interrupted(signum)

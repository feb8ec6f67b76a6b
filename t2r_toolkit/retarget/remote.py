"""A registered retargeter in a process of its own (`RemoteRetargeter`)."""

from __future__ import annotations

import logging
import multiprocessing
from typing import TYPE_CHECKING

from t2r_toolkit.errors import T2RError
from t2r_toolkit.retarget.contract import Observation, RobotTarget

if TYPE_CHECKING:
    from t2r_toolkit.sim.objects import ObjectGeometry

log = logging.getLogger(__name__)


class RemoteRetargeter:
    """A registered retargeter in a process of its own (spawned): ``push`` sends the frame and waits for its target
    without holding the GIL, so several hands' IK (mostly Python around small QPs) and the tick's simulation do not
    take turns on one interpreter lock. Errors in the process (a bad frame, a failed start) are raised by ``push``
    and `wait_ready` as they were raised there.

        remote = RemoteRetargeter("kinematic", "leap"); remote.wait_ready(30.0)
        target = remote.push(obs)             # on a `RetargetWorker` thread
        remote.close()
    """

    def __init__(self, retargeter: str, hand: str, *, geometry: ObjectGeometry | None = None,
                 allow_outside: bool = False, collision: str | None = None):
        from t2r_toolkit.hands.spec import find_hand
        from t2r_toolkit.retarget.registry import retargeter_needs

        self.spec = find_hand(hand, allow_outside=allow_outside, collision=collision)
        self.needs = retargeter_needs(retargeter)
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=_serve_retargeter, args=(child, retargeter, hand, geometry, allow_outside, collision),
                                    name=f"t2r retarget {hand}", daemon=True)
        self._process.start()
        child.close()
        self.name = hand

    @property
    def pid(self) -> int:
        return self._process.pid

    def wait_ready(self, timeout: float) -> None:
        if not self._conn.poll(timeout):
            self.close()
            raise T2RError(f"the retargeting process for {self.name!r} did not start within {timeout:.0f} s")
        ok, value = self._conn.recv()
        if not ok:
            self.close()
            raise value

    def push(self, obs: Observation) -> RobotTarget:
        self._conn.send(obs)
        try:
            ok, value = self._conn.recv()
        except EOFError:
            raise T2RError(f"the retargeting process for {self.name!r} ended "
                           f"(exit code {self._process.exitcode})") from None
        if not ok:
            raise value
        return value

    def close(self) -> None:
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._process.join(2.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(1.0)
        self._conn.close()


def _serve_retargeter(conn, name: str, hand: str, geometry: ObjectGeometry | None, allow_outside: bool,
                      collision: str | None = None) -> None:
    """The body of a `RemoteRetargeter` process: build the retargeter, then answer observations until told to stop."""
    try:
        from t2r_toolkit.hands.spec import find_hand
        from t2r_toolkit.retarget.registry import build_retargeter

        spec = find_hand(hand, allow_outside=allow_outside, collision=collision)
        retargeter = build_retargeter(name, spec, geometry=geometry, live=True)
    except Exception as exc:  # noqa: BLE001 - handed to the parent
        conn.send((False, _picklable(exc)))
        return
    conn.send((True, "ready"))
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        try:
            result = (True, retargeter.push(job))
        except Exception as exc:  # noqa: BLE001 - handed to the parent, which decides
            result = (False, _picklable(exc))
        conn.send(result)


def _picklable(exc: Exception) -> Exception:
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001
        return T2RError(f"{type(exc).__name__}: {exc}")

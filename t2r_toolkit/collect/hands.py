"""One target hand in the live loop: its retargeter on a worker thread (`RetargetWorker`), optionally in its own
process (`RemoteRetargeter`), and its simulation (`HandSim`)."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HUMAN_REGIONS, HandSpec
from t2r_toolkit.retarget.contract import Observation
from t2r_toolkit.retarget.remote import RemoteRetargeter
from t2r_toolkit.sim.reconstruct import ContactState, Reconstructor
from t2r_toolkit.types import HandMotionFrame

log = logging.getLogger(__name__)


# -- hands ------------------------------------------------------------------------------------------------
class RetargetWorker:
    """Runs one hand's retargeter on its own thread, so that a slow frame never holds up a tick.

    The tick hands over the newest hand frame (`submit`: a frame still waiting is replaced, never queued) and takes
    the result (`take`), waiting for it at most until a deadline, and only for a frame the worker could start at
    once: a warm IK frame (about 1 ms on LEAP) lands in the tick that submitted it; a slow one (a cold start, 40-80
    ms on the first frame and on re-acquisition) lands in a later tick, and the ticks meanwhile go on with the last
    target. An exception raised by the retargeter is re-raised by `take` on the tick's thread."""

    def __init__(self, name: str, push: Callable[..., Any]):
        self._push = push
        self._cond = threading.Condition()
        self._job: tuple | None = None
        """(frame,) or (frame, object pose): the arguments of the next push."""
        self._busy = False
        self._fresh = False
        """The job waiting was submitted to an idle worker (the tick may wait for it)."""
        self._result: tuple[bool, Any] | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=f"retarget {name}", daemon=True)
        self._thread.start()

    def submit(self, obs: Observation) -> None:
        """Retarget ``obs`` next (a newer observation replaces one not yet started)."""
        with self._cond:
            self._fresh = not self._busy
            self._job = (obs,)
            self._cond.notify_all()

    def take(self, deadline: float) -> tuple[bool, Any] | None:
        """``(ok, target or exception)`` of the newest finished frame, or None; waits until ``deadline``
        (`time.perf_counter`) for a frame submitted to an idle worker."""
        with self._cond:
            while self._fresh and self._result is None:
                left = deadline - time.perf_counter()
                if left <= 0 or not self._cond.wait(left):
                    break
            result, self._result = self._result, None
            return result

    def stop(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._job is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                job, self._job, self._busy = self._job, None, True
            try:
                result = (True, self._push(*job))
            except Exception as exc:  # noqa: BLE001 - handed to the tick, which decides
                result = (False, exc)
            with self._cond:
                self._result, self._busy, self._fresh = result, False, False
                self._cond.notify_all()


class HandSim:
    """One target hand: its retargeter (on a `RetargetWorker`) and its own simulation of the task scene (tracked
    object)."""

    def __init__(self, label: str, spec: HandSpec, retargeter, build_task: Callable):
        self.label, self.spec, self.retargeter = label, spec, retargeter
        self.rec = Reconstructor(spec, build_task, mode="tracked")
        self.human_index = np.array([HUMAN_REGIONS.index(r.human) for r in spec.tactile_regions.values()])
        self.regions = tuple(spec.tactile_regions)
        self.target = None
        self.target_t_host = math.nan
        """`time.time` [s] at which the hand frame behind `target` reached this machine (its ``t_host``)."""
        self._submitted: deque[tuple[float, float]] = deque(maxlen=16)
        """(t, t_host) of the frames submitted lately: a target names its frame by ``t`` only."""
        self.state: ContactState | None = None
        self.errors: dict[str, int] = {}
        self.worker = RetargetWorker(label, retargeter.push)
        self.needs = retargeter.needs
        self.history: deque[Observation] = deque(maxlen=self.needs.history)

    def close(self) -> None:
        self.worker.stop()
        if isinstance(self.retargeter, RemoteRetargeter):
            self.retargeter.close()

    def submit(self, frame: HandMotionFrame, object_pose: np.ndarray, human9: np.ndarray | None) -> None:
        """Retarget ``frame`` next, with what the retargeter needs: the tracked ``object_pose`` (7,), the human's
        touch on this hand's regions (from ``human9``, T1..T5 P1..P4; None before the first glove frame), history."""
        needs = self.needs
        obs = Observation(t=frame.t, hand=frame, object_pose=object_pose if needs.object_pose else None,
                          touch=human9[self.human_index] if needs.human_touch and human9 is not None else None)
        if needs.history > 1:
            self.history.append(obs)
            obs = replace(obs, history=tuple(self.history))
        self._submitted.append((frame.t, frame.t_host))
        self.worker.submit(obs)

    def take(self, deadline: float) -> None:
        """Adopt the worker's newest target, if one is ready by ``deadline``."""
        from t2r_toolkit.reference.guards import KeypointError

        result = self.worker.take(deadline)
        if result is None:
            return
        ok, target = result
        if not ok:
            if not isinstance(target, KeypointError):
                raise target
            # a systematic input mistake: shown and counted, the last target held
            reason = str(target)
            if reason not in self.errors:
                log.warning("%s: %s", self.label, reason)
            self.errors[reason] = self.errors.get(reason, 0) + 1
            return
        if target.q_base is None:
            if target.held:
                return  # nothing accepted yet (the first frames were held or rejected)
            raise T2RError(f"retargeter for {self.label!r} gives no base targets (a fixed wrist); "
                           "collect drives the hand's floating base: use a free-wrist retargeter")
        self.target = target
        self.target_t_host = next((host for t, host in reversed(self._submitted) if t == target.t), math.nan)

    def reset(self, pose: np.ndarray) -> None:
        self.rec.reset(self.target.q, self.target.q_base, pose)

    def step(self, dt: float, pose: np.ndarray) -> ContactState:
        self.state = self.rec.step(self.target.q, self.target.q_base, dt, pose)
        return self.state

    @property
    def targets_row(self) -> np.ndarray:
        return np.concatenate([self.target.q, self.target.q_base])



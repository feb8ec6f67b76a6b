"""The runner of a real hand: one bus thread that owns the robot, with the safety rules applied every cycle.

    with HandController.for_robot(robot) as hand:      # open, enable, start the bus thread at control_hz
        hand.move_to(q0)                                # the slow approach from the present pose
        for q in trajectory:
            hand.command(q)                             # the newest target; the bus thread follows it
            ...
    # exit: the bus thread stops, torque off, port closed

Each cycle reads the state (`Robot.read`), checks the current, picks the goal and writes it:
- no target yet: hold the pose found at start;
- the approach: the offset between the start pose and the first target is removed at ``approach_velocity``
  while the goal follows the target's own motion; then the target is tracked. Every goal moves at most
  ``max_velocity`` per cycle (`SafetyFilter`) and stays inside the joint limits;
- the watchdog: no `command` for ``hold_after_s``: hold the last goal; for ``torque_off_after_s``: torque off;
- ``max_bus_errors`` failed cycles in a row, a current past the limit, or any error in the thread: torque off.
A stop leaves `fault` set (one line); the next `command` raises it as a `RobotError`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Self

import numpy as np

from t2r_toolkit.robot.base import BusError, Robot, RobotError
from t2r_toolkit.robot.config import Safety, robot_config
from t2r_toolkit.robot.safety import JointLimits, SafetyFilter, overcurrent
from t2r_toolkit.robot.signals import critical
from t2r_toolkit.types import JointsFrame

log = logging.getLogger(__name__)

Phase = Literal["start", "approach", "track", "hold"]
REACHED_RAD = 1e-3
"""[rad] the approach is over once every goal is this close to the first target."""


@dataclass(frozen=True)
class Cycle:
    """One bus cycle, as the ``on_cycle`` callback sees it (called from the bus thread)."""

    state: JointsFrame
    """What the motors reported (``t_host``: `time.time` of the read)."""
    goal: np.ndarray
    """(dof,) [rad] the goal written this cycle, after the safety rules."""
    target: np.ndarray | None
    """(dof,) [rad] the newest commanded target (None before the first command)."""
    phase: Phase
    bus_s: float
    """[s] the cycle's bus time: the read plus the write."""
    clamped: bool = False
    """The velocity clamp held the goal back from the (limit-clipped) target this cycle."""


class HandController:
    """See the module docstring. ``current_limit_ma``: the limit the overcurrent check compares against."""

    def __init__(self, robot: Robot, limits: JointLimits, safety: Safety, *, current_limit_ma: float,
                 on_cycle: Callable[[Cycle], None] | None = None):
        self.robot = robot
        self.limits = limits
        self.safety = safety
        self.filter = SafetyFilter(limits, safety)
        self.current_limit_ma = current_limit_ma
        self.on_cycle = on_cycle
        self.period = 1.0 / safety.control_hz
        self.fault: str | None = None
        """Why the controller stopped itself (watchdog, bus, current), one line; None while running."""
        self.confirmed_off: int | None = None
        """Motors that confirmed torque off at the stop (None until then)."""
        self.state: JointsFrame | None = None
        self.approached = threading.Event()
        self.cycles = 0
        self.bus_errors = 0
        """Failed cycles, recovered or not."""
        self.clamped_cycles = 0
        """Tracking cycles in which the velocity clamp held a goal back."""
        self._lock = threading.Lock()
        self._target: np.ndarray | None = None
        self._commanded_at = math.nan
        self._goal: np.ndarray | None = None
        self._offset: np.ndarray | None = None
        """(dof,) [rad] during the approach: what is left of the start pose's offset from the first target."""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = math.nan
        self._open = False
        self._enabling = False

    @classmethod
    def for_robot(cls, robot: Robot, *, safety: Safety | None = None, **kw) -> HandController:
        """A controller with the robot's hand file settings: its joint limits, ``[robot.safety]``, current limit."""
        config = robot_config(robot.spec)
        safety = safety or config.safety
        return cls(robot, JointLimits.from_hand(robot.spec, safety.joint_margin), safety,
                   current_limit_ma=config.current_limit_ma, **kw)

    # -- lifecycle --------------------------------------------------------------------------------------
    def start(self) -> JointsFrame:
        """Open the robot, refuse a pose outside the limits, enable torque, start the bus thread; the start pose."""
        self.robot.open()
        self._open = True
        try:
            first = self.robot.read()
            self.limits.check_start(first.position)
            self._enabling = True  # from here on, closing must disable torque
            self.robot.enable()
            self.state = first
            self._goal = self.limits.clip(first.position)
        except BaseException:
            self.close()
            raise
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="robot-bus", daemon=True)
        self._thread.start()
        return first

    def close(self) -> int:
        """Stop the bus thread, disable torque, release the port; how many motors confirmed torque off."""
        with critical():
            self._stop.set()
            if self._thread is not None:
                self._thread.join(timeout=2.0)
                self._thread = None
            if self._open:
                if self.confirmed_off is None and self._enabling:
                    self.confirmed_off = self.robot.disable()
                self.robot.close()
                self._open = False
        return self.confirmed_off or 0

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- commands (any thread) --------------------------------------------------------------------------
    def command(self, q: np.ndarray) -> None:
        """Set the target (dof,) [rad]; raises the stop's reason as a `RobotError` once the controller stopped."""
        if self.fault is not None:
            raise RobotError(self.fault)
        q = np.asarray(q, float)
        if q.shape != (self.robot.dof,) or not np.all(np.isfinite(q)):
            raise RobotError(f"command: expected {self.robot.dof} finite joint angles [rad], got shape {q.shape}")
        with self._lock:
            self._target = q.copy()
            self._commanded_at = time.monotonic()

    def move_to(self, q: np.ndarray, timeout: float | None = None) -> float:
        """Command ``q`` until the goal has reached it (the slow approach on a first target); seconds it took."""
        t0 = time.monotonic()
        if timeout is None:
            start = self._goal if self._goal is not None else self.limits.clip(q)
            distance = float(np.max(np.abs(self.limits.clip(q) - start)))
            timeout = 2.0 + 1.5 * distance / min(self.safety.approach_velocity, self.safety.max_velocity)
        while True:
            self.command(q)
            if self.approached.wait(self.period) and self._reached(q):
                return time.monotonic() - t0
            if time.monotonic() - t0 > timeout:
                raise RobotError(f"the hand did not reach its target within {timeout:.1f} s")

    def _reached(self, q: np.ndarray) -> bool:
        goal = self._goal
        return goal is not None and float(np.max(np.abs(goal - self.limits.clip(q)))) <= REACHED_RAD

    # -- the bus thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        errors, next_t = 0, time.monotonic()
        try:
            while not self._stop.is_set():
                t0 = time.perf_counter()
                try:
                    state = self.robot.read()
                    read_s = time.perf_counter() - t0
                    stop = self._check(state)
                    if stop:
                        return self._safe_stop(stop)
                    goal, target, phase = self._next_goal()
                    if goal is None:
                        return  # the watchdog tripped
                    t1 = time.perf_counter()
                    self.robot.write(goal)
                    bus_s = read_s + time.perf_counter() - t1
                    errors = 0
                except BusError as exc:
                    errors += 1
                    self.bus_errors += 1
                    if errors >= self.safety.max_bus_errors:
                        return self._safe_stop(f"{exc} ({errors} failed cycles in a row)")
                    log.info("%s (cycle %d failed, %d in a row)", exc, self.cycles, errors)
                else:
                    self._goal, self.state = goal, state
                    self.cycles += 1
                    clamped = phase == "track" and float(np.max(np.abs(goal - self.limits.clip(target)))) > REACHED_RAD
                    self.clamped_cycles += clamped
                    if self.on_cycle is not None:
                        self.on_cycle(Cycle(state, goal, target, phase, bus_s, clamped))
                next_t += self.period
                delay = next_t - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                elif delay < -5 * self.period:
                    next_t = time.monotonic()  # a stall: restart the schedule rather than burst
        except Exception as exc:  # any failure in the thread must end in torque off
            log.exception("robot bus thread failed")
            self._safe_stop(f"internal error in the bus thread: {type(exc).__name__}: {exc}")

    def _check(self, state: JointsFrame) -> str | None:
        k = overcurrent(state.effort, self.current_limit_ma, self.safety.overcurrent_ratio)
        if k is None:
            return None
        joint = self.limits.joints[k]
        return (f"{self.robot.uri}: joint {joint!r} draws {1000 * abs(state.effort[k]):.0f} mA, over "
                f"{self.safety.overcurrent_ratio:g} x its {self.current_limit_ma:.0f} mA limit")

    def _next_goal(self) -> tuple[np.ndarray | None, np.ndarray | None, Phase]:
        with self._lock:
            target, since = self._target, self._commanded_at
        now = time.monotonic()
        age = now - (since if target is not None else self._started)
        if age > self.safety.torque_off_after_s:
            what = "no command" if target is None else "no new command"
            self._safe_stop(f"watchdog: {what} for {age:.2f} s (limit {self.safety.torque_off_after_s:g} s)")
            return None, target, "hold"
        if target is None:
            return self._goal, None, "start"
        if age > self.safety.hold_after_s:
            return self._goal, target, "hold"
        if self.approached.is_set():
            return self.filter(self._goal, target), target, "track"
        # the approach: the offset between the start pose and the first target shrinks at approach_velocity while
        # the goal follows the target's own motion, so that it ends even when the target keeps moving (live)
        clipped = self.limits.clip(target)
        if self._offset is None:
            self._offset = self._goal - clipped
        step = self.filter.approach_step
        self._offset = self._offset - np.clip(self._offset, -step, step)
        goal = self.filter(self._goal, clipped + self._offset)
        if not np.any(self._offset) and float(np.max(np.abs(goal - clipped))) <= REACHED_RAD:
            self.approached.set()
        return goal, target, "approach"

    def _safe_stop(self, reason: str) -> None:
        """Torque off from the bus thread and leave ``fault`` = the reason (one line)."""
        self.confirmed_off = self.robot.disable()
        self.fault = f"{reason}; torque disabled ({self.confirmed_off}/{self.robot.dof} motors confirmed)"
        log.info("safe stop: %s", self.fault)  # surfaced by `command` as a RobotError: one line, not two
        self._stop.set()

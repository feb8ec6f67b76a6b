"""Replay a demonstration on a real hand: its retargeted joint trajectory, with the robot's state recorded.

    plan = plan_replay(read_demo("pick.mcap"), spec, "kinematic")       # (T,) demo times, (T, dof) targets
    with HandController.for_robot(open_robot(uri, spec), on_cycle=recording.on_cycle) as hand:
        result = play(plan, hand, speed=0.5, clock=clock)
    tracking_error(plan, recording.cycles)                             # measured - planned [rad]

`plan_replay` gets the targets from the retargeter registry (`t2r_toolkit.retarget.registry`) and the offline
runner (`t2r_toolkit.retarget.offline.run_retargeter`) on the prepared demonstration, as ``t2r eval`` does. `play` approaches the first target slowly, then commands the target of the demonstration time
``t_demo = t_first + speed * (wall - wall_start)`` every control cycle. The recording of what the robot did is
`t2r_toolkit.robot.recording`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.retarget import DEFAULT as DEFAULT_RETARGETER

if TYPE_CHECKING:
    from t2r_toolkit.demo.model import Demo
    from t2r_toolkit.hands.spec import HandSpec
    from t2r_toolkit.robot.controller import HandController
    from t2r_toolkit.robot.recording import DemoClock

log = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 90.0
"""[Hz] the rate a demonstration is prepared at when its hand motion's own rate is unknown (MANUS's)."""


@dataclass(frozen=True, eq=False)
class ReplayPlan:
    """The joint trajectory to play: ``q[k]`` at demonstration time ``t[k]``."""

    t: np.ndarray
    """(T,) [s] on the demonstration's clock (its keypoint stream's ``t``)."""
    q: np.ndarray
    """(T, dof) [rad] in the hand file's joint order."""
    hand: str
    retargeter: str
    source: str
    """The demonstration file."""

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def at(self, t: float) -> np.ndarray:
        """(dof,) [rad] the target at demonstration time ``t`` (linear between samples, held at the ends)."""
        k = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))
        if k + 1 >= len(self.t) or t <= self.t[k]:
            return self.q[k].copy()
        a = (t - self.t[k]) / (self.t[k + 1] - self.t[k])
        return self.q[k] + a * (self.q[k + 1] - self.q[k])


def plan_replay(demo: Demo, spec: HandSpec, retargeter: str = DEFAULT_RETARGETER, *, start_s: float = 0.0,
                duration_s: float | None = None, rate_hz: float | None = None,
                progress: Callable[[int, int], None] | None = None) -> ReplayPlan:
    """The trajectory of ``demo`` on ``spec`` by the registered retargeter ``retargeter``, cut to
    [start_s, start_s + duration_s] of its span; the demonstration is prepared at ``rate_hz`` (default: its hand
    motion's own rate)."""
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter, retargeter_needs

    needs = retargeter_needs(retargeter)
    if rate_hz is None:
        rate_hz = demo.rate("/human/keypoints") if "/human/keypoints" in demo else math.nan
        rate_hz = rate_hz if math.isfinite(rate_hz) else DEFAULT_RATE_HZ
    prepared = prepare(demo, rate_hz, touch=needs.human_touch, purpose="to replay")
    geometry = None
    if needs.object_geometry:
        from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

        geometry = task_object_geometry(scene_builder(prepared.meta), prepared.meta.object or "object")
    result = run_retargeter(build_retargeter(retargeter, spec, geometry=geometry), prepared, progress=progress)
    t, q = np.asarray(result.t, float), np.asarray(result.q, float)
    if len(t) < 2:
        raise T2RError(f"{demo.path or 'demo'}: fewer than two retargeted frames to replay")
    t0 = float(t[0]) + start_s
    t1 = float(t[-1]) if duration_s is None else t0 + duration_s
    keep = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if keep.sum() < 2:
        raise T2RError(f"{demo.path or 'demo'}: --start {start_s:g} s / --duration {duration_s} s leaves fewer than "
                       f"two frames of its {float(t[-1] - t[0]):.2f} s")
    return ReplayPlan(t[keep].copy(), q[keep].copy(), spec.name, retargeter, str(demo.path or "demo"))


# -- playing ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Tracking:
    """Measured minus planned joint angle over the played cycles [rad]."""

    median: float
    p95: float
    max: float
    rms_per_joint: np.ndarray = field(repr=False)
    cycles: int


def tracking_error(plan: ReplayPlan, cycles: Sequence[tuple[float, str, np.ndarray, Any]]) -> Tracking:
    """|measured - planned| of every joint on the cycles played inside the plan's span (not the approach)."""
    rows = [(t, q) for t, phase, q, _ in cycles if phase == "track" and plan.t[0] <= t <= plan.t[-1]]
    if not rows:
        return Tracking(math.nan, math.nan, math.nan, np.full(plan.q.shape[1], np.nan), 0)
    err = np.array([q - plan.at(t) for t, q in rows])
    a = np.abs(err)
    return Tracking(float(np.median(a)), float(np.percentile(a, 95)), float(a.max()),
                    np.sqrt(np.mean(err ** 2, axis=0)), len(rows))


@dataclass(frozen=True)
class PlayResult:
    approach_s: float
    played_s: float
    """[s] wall time of the trajectory part."""
    completed: bool


def play(plan: ReplayPlan, hand: HandController, *, speed: float = 1.0, clock: DemoClock | None = None) -> PlayResult:
    """Approach ``plan``'s first target, then play it at ``speed``; ``clock.wall_start`` is set when playing starts."""
    if not speed > 0:
        raise T2RError(f"--speed must be positive, got {speed}")
    approach_s = hand.move_to(plan.q[0])
    wall0 = time.time()
    if clock is not None:
        clock.wall_start = wall0
    span = plan.duration / speed
    while True:
        elapsed = time.time() - wall0
        hand.command(plan.at(plan.t[0] + speed * min(elapsed, span)))
        if elapsed >= span:
            break
        time.sleep(hand.period)
    hold_until = time.monotonic() + 0.1  # let the last goal settle into the recording
    while time.monotonic() < hold_until:
        hand.command(plan.q[-1])
        time.sleep(hand.period)
    return PlayResult(approach_s, time.time() - wall0, True)

"""What every goal passes before it reaches a motor: joint limits, a per-cycle velocity clamp, a current check.

    limits = JointLimits.from_hand(spec)                     # the model's joint ranges, in joint order
    step = SafetyFilter(limits, config.safety)
    goal = step(previous_goal, target)       # inside the limits, at most max_velocity / control_hz away

Limits are the hand model's joint ranges (the MJCF/URDF the hand file names) shrunk by ``safety.joint_margin``:
in current-based position mode the motors apply no position limit of their own, so this clip is the only one.
The clamp is per cycle, not per second of wall time: a late cycle moves no further than an on-time one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from t2r_toolkit.robot.base import RobotError

if TYPE_CHECKING:
    from t2r_toolkit.hands.spec import HandSpec
    from t2r_toolkit.robot.config import Safety

START_TOLERANCE = 0.05
"""[rad] how far outside its limits a joint may be found at start (sensor noise, a finger resting on a stop)
before the controller refuses to move it: further out means a wrong zero offset or a bent finger."""


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Joint ranges [rad] in the hand file's joint order."""

    joints: tuple[str, ...]
    lower: np.ndarray
    """(dof,) [rad]"""
    upper: np.ndarray
    """(dof,) [rad]"""
    source: str = "<memory>"
    """Where they come from (the model file), for messages."""

    @classmethod
    def from_hand(cls, spec: HandSpec, margin: float = 0.0) -> JointLimits:
        """The ranges of ``spec``'s model joints, ``margin`` [rad] inside each end."""
        from t2r_toolkit.hands.model import build_hand

        hand = build_hand(spec)
        lower, upper = hand.lower + margin, hand.upper - margin
        bad = [j for j, lo, hi in zip(spec.joints, lower, upper) if not lo < hi]
        if bad:
            raise RobotError(f"{spec.file.name}: robot.safety.joint_margin {margin} leaves no range for joint(s) "
                             f"{', '.join(bad)}")
        return cls(tuple(spec.joints), lower, upper, spec.model_path.name)

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(q, float), self.lower, self.upper)

    def check_start(self, q: np.ndarray, tolerance: float = START_TOLERANCE) -> None:
        """Raise a `RobotError` if the present pose ``q`` is further than ``tolerance`` outside the limits."""
        q = np.asarray(q, float)
        out = np.maximum(self.lower - q, q - self.upper)
        bad = np.nonzero(out > tolerance)[0]
        if len(bad):
            k = int(bad[np.argmax(out[bad])])
            raise RobotError(f"joint {self.joints[k]!r} is at {q[k]:.3f} rad, outside its limits "
                             f"[{self.lower[k]:.3f}, {self.upper[k]:.3f}] in {self.source}"
                             + (f" (and {len(bad) - 1} more)" if len(bad) > 1 else "")
                             + ": check robot.zero_offset / robot.direction, or move the finger with torque off")


class SafetyFilter:
    """Target -> goal: clip into the limits, then move at most one cycle's worth from the previous goal."""

    def __init__(self, limits: JointLimits, safety: Safety):
        self.limits = limits
        self.max_step = safety.max_velocity / safety.control_hz
        """[rad] per cycle, tracking."""
        self.approach_step = min(safety.approach_velocity, safety.max_velocity) / safety.control_hz
        """[rad] per cycle by which the controller's approach removes the start pose's offset."""

    def __call__(self, previous: np.ndarray, target: np.ndarray) -> np.ndarray:
        step = self.max_step
        goal = self.limits.clip(target)
        goal = np.clip(goal, previous - step, previous + step)
        return self.limits.clip(goal)  # the previous goal is inside, so this only guards against rounding


def overcurrent(current_a: np.ndarray | None, limit_ma: float, ratio: float) -> int | None:
    """Index of the first joint whose |current| exceeds ``ratio * limit_ma``, or None."""
    if current_a is None:
        return None
    over = np.nonzero(np.abs(np.asarray(current_a, float)) * 1000.0 > ratio * limit_ma)[0]
    return int(over[0]) if len(over) else None

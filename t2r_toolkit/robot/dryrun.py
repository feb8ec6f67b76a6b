"""``--dry-run``: a robot that reads the real bus but writes nothing to it; what it would send is printed.

The present pose is read (pings and state reads only), so the printed approach starts where the hand really
is; configuration, torque and goals never reach the motors. Every goal is shown in radians and, for robots
that map angles to motor ticks (Dynamixel), in ticks.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from t2r_toolkit.robot.base import Robot
from t2r_toolkit.types import JointsFrame


class DryRunRobot(Robot):
    """Wraps ``robot``: `open`/`read`/`describe` go to it, `enable`/`write`/`disable` go to ``echo`` instead."""

    def __init__(self, robot: Robot, echo: Callable[[str], None]):
        super().__init__(robot.target, robot.spec)
        self.scheme = robot.scheme
        self.inner = robot
        self.echo = echo
        self.writes = 0
        self._t0: float | None = None

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self.inner.close()

    def enable(self) -> None:
        self.echo(f"dry run: would configure {self.inner.uri} and enable torque (nothing is written)")

    def disable(self) -> int:
        self.echo("dry run: would disable torque")
        return self.dof

    def read(self) -> JointsFrame:
        return self.inner.read()

    def write(self, q: np.ndarray) -> None:
        import time

        now = time.monotonic()
        self._t0 = now if self._t0 is None else self._t0
        ticks = getattr(self.inner, "map", None)
        text = " ".join(f"{v:+.3f}" for v in q)
        if ticks is not None:
            text += " | ticks " + " ".join(str(int(v)) for v in ticks.ticks(q))
        self.echo(f"t={now - self._t0:7.3f} s goal [rad] {text}")
        self.writes += 1

    def describe(self) -> list[dict[str, Any]]:
        return self.inner.describe()

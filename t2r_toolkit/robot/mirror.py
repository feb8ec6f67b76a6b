"""``t2r collect --robot URI``: the live loop's retargeted hand mirrored on a real robot.

    mirror = RobotMirror("dynamixel:/dev/ttyUSB0", spec)
    mirror.start()                  # open, enable torque, start the bus thread (`HandController`)
    mirror.update(target)           # every tick: the hand's newest `RobotTarget` (None before the first)
    mirror.close()                  # torque off

Every safety rule of the controller applies: the first target is approached slowly from the present pose, every
goal is clipped and clamped, and a loop that stops ticking trips the watchdog. A fault the controller stopped on is
raised by the next `update` as a `RobotError`, which ends the collection (its episode is kept).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from t2r_toolkit.robot.base import open_robot
from t2r_toolkit.robot.controller import HandController

if TYPE_CHECKING:
    from t2r_toolkit.hands.spec import HandSpec


class RobotMirror:
    """One hand's targets, tick by tick, on the robot at ``uri``."""

    def __init__(self, uri: str, spec: HandSpec):
        self.uri = uri
        self.controller = HandController.for_robot(open_robot(uri, spec))
        self.updates = 0

    def start(self) -> None:
        self.controller.start()

    def update(self, target: Any) -> None:
        """Command ``target.q`` (a `RobotTarget`); None (no target yet) keeps the robot where it is."""
        if target is not None:
            self.controller.command(target.q)
            self.updates += 1

    def close(self) -> int:
        """Torque off; the motors that confirmed it."""
        return self.controller.close()

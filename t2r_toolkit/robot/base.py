"""The robot protocol: a real hand opened from a URI, read and commanded in the hand file's joint order.

    robot = open_robot("dynamixel:/dev/ttyUSB0", spec)   # a registered robot plugin, for this hand
    with robot:                                         # open: connect, every motor must answer
        robot.enable()                                  # operating mode, gains, current limit, torque on
        state = robot.read()                            # JointsFrame: position [rad], velocity [rad/s], current [A]
        robot.write(q)                                  # goal positions [rad], (dof,)
        robot.disable()                                 # torque off

A robot is raw: it sends what it is given. Limits, the velocity clamp, the approach and the watchdog are the
controller's (`t2r_toolkit.robot.controller`), which every command of the toolkit goes through.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar, Self

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.types import JointsFrame

if TYPE_CHECKING:
    from t2r_toolkit.hands.spec import HandSpec

log = logging.getLogger(__name__)


class RobotError(T2RError):
    """A robot cannot be opened or used: no such port, a motor missing, a bad option, a safety stop."""


class BusError(RobotError):
    """The bus failed during a cycle: a motor did not answer, a status packet was corrupt, the port vanished."""

    def __init__(self, message: str, *, motor: int | None = None, kind: str = "bus"):
        super().__init__(message)
        self.motor = motor
        self.kind = kind
        """``timeout`` | ``corrupt`` | ``hardware`` | ``port`` | ``bus``."""


class Robot(ABC):
    """Base of robot plugins. Subclasses set ``scheme`` and implement the methods below."""

    scheme: ClassVar[str]
    emulator: ClassVar[str | None] = None
    """``module:Class`` of an emulator of this robot's bus (``t2r robots emulate HAND``), if any."""

    def __init__(self, target: str, spec: HandSpec, **options: Any):
        self.target = target
        self.spec = spec
        self.options = options

    @property
    def uri(self) -> str:
        return f"{self.scheme}:{self.target}"

    @property
    def dof(self) -> int:
        return self.spec.dof

    @abstractmethod
    def open(self) -> None:
        """Connect and check that every motor answers; a `RobotError` naming the missing ones otherwise."""

    @abstractmethod
    def close(self) -> None:
        """Release the port (does not change torque: call `disable` first)."""

    @abstractmethod
    def enable(self) -> None:
        """Configure the motors (operating mode, current limit, gains), hold the present pose, torque on."""

    @abstractmethod
    def disable(self) -> int:
        """Torque off on every motor; returns how many confirmed it (best effort, never raises)."""

    @abstractmethod
    def read(self) -> JointsFrame:
        """The present state: position [rad], velocity [rad/s], effort = motor current [A]; `BusError` on failure."""

    @abstractmethod
    def write(self, q: np.ndarray) -> None:
        """Send goal positions ``q`` (dof,) [rad]; `BusError` on failure."""

    def describe(self) -> list[dict[str, Any]]:
        """Per motor: id, joint, and what it reports (model, firmware, temperature, ...), for ``t2r robots probe``."""
        return []

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def robot_factory(scheme: str) -> Any:
    """The registered robot class for ``scheme`` (registered lazily as ``"module:Class"``)."""
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.sensors.base import resolve

    return resolve(get_plugins()["robots"].get(scheme))


def open_robot(uri: str, spec: HandSpec, **options: Any) -> Robot:
    """Create (not yet open) the robot for ``uri`` (``SCHEME:TARGET[?KEY=VALUE...]``) driving hand ``spec``.

    The hand's ``[robot]`` section must name the same driver as the URI's scheme.
    """
    from t2r_toolkit.robot.config import robot_config
    from t2r_toolkit.sensors.base import SensorError, parse_uri, split_query

    try:
        scheme, target = parse_uri(uri)
        target, query = split_query(target)
    except SensorError as exc:
        raise RobotError(str(exc).replace("source", "robot", 1).replace("juqiao:/dev/ttyACM0",
                                                                        "dynamixel:/dev/ttyUSB0")) from None
    config = robot_config(spec)
    factory = robot_factory(scheme)
    if config.driver != scheme:
        raise RobotError(f"{uri}: hand {spec.name!r} is driven by {config.driver!r} ({spec.file.name}: robot.driver), "
                         f"not {scheme!r}")
    return factory(target, spec, **{**query, **options})

"""The ``[robot]`` section of a hand file: how the real hand's motors map onto the hand file's joints.

    [robot]
    driver = "dynamixel"          # the robot plugin (`t2r robots list`) that drives this hand
    baud = 4000000
    ids = [0, 1, 2, ..., 15]      # motor id of each joint, in the hand file's joint order
    zero_offset = 3.141592653589793   # motor angle [rad] at joint angle 0 (one value or one per joint)
    direction = 1                 # +1 / -1: the motor turns with / against the joint axis

    motor_angle [rad] = zero_offset + direction * joint_angle

Every field is documented in ``docs/hand-file.md`` and ``docs/real-robot.md``. This module only checks the
section's own structure; `t2r_toolkit.robot.config.robot_config` checks it against the hand (one motor id per joint).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from t2r_toolkit.config import StrictModel, unique

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Gain = Annotated[int, Field(ge=0, le=16383)]
"""A Dynamixel X-series gain register value (2 bytes, 0-16383)."""

OPERATING_MODES = {"position": 3, "extended_position": 4, "current_based_position": 5}
"""Operating modes that follow a goal position, by name -> the Dynamixel Operating Mode (address 11) value."""


class MotorGains(StrictModel):
    """Position PID gains in the motor's register units (Dynamixel X: Position P/I/D Gain, addresses 84/82/80)."""

    p: Gain | None = None
    i: Gain | None = None
    d: Gain | None = None


class Gains(MotorGains):
    """Gains of every motor, with per-joint overrides by joint name."""

    p: Gain = 800
    i: Gain = 0
    d: Gain = 0
    joints: dict[str, MotorGains] = Field(default_factory=dict)
    """Per-joint overrides, by joint name."""

    def of(self, joint: str) -> tuple[int, int, int]:
        """(p, i, d) of ``joint``: its override where given, else the default."""
        own = self.joints.get(joint, MotorGains())
        return (self.p if own.p is None else own.p, self.i if own.i is None else own.i,
                self.d if own.d is None else own.d)


class Safety(StrictModel):
    """The limits the controller enforces on every command (`t2r_toolkit.robot.safety`)."""

    control_hz: PositiveFloat = 100.0
    """Bus cycles per second: one goal write and one state read each."""
    max_velocity: PositiveFloat = 6.0
    """[rad/s] per-tick clamp: a goal moves at most ``max_velocity / control_hz`` per cycle."""
    approach_velocity: PositiveFloat = 0.5
    """[rad/s] the clamp while moving from the present pose to the first target."""
    hold_after_s: PositiveFloat = 0.2
    """[s] without a new command the controller stops moving towards the last target and holds the last goal."""
    torque_off_after_s: PositiveFloat = 1.0
    """[s] without a new command torque is disabled (the watchdog trips)."""
    max_bus_errors: Annotated[int, Field(ge=1)] = 3
    """Failed cycles in a row (a motor silent, a corrupt status packet) before a safe stop."""
    overcurrent_ratio: Annotated[float, Field(gt=1)] = 1.5
    """A present current above ``current_limit_ma`` times this is a fault: the motor ignores its limit."""
    joint_margin: NonNegFloat = 0.0
    """[rad] kept inside each joint limit of the model."""

    @model_validator(mode="after")
    def _order(self) -> Safety:
        if self.torque_off_after_s <= self.hold_after_s:
            raise ValueError(f"torque_off_after_s ({self.torque_off_after_s}) must be longer than hold_after_s "
                             f"({self.hold_after_s}): the watchdog holds first, then disables torque")
        return self


class RobotConfig(StrictModel):
    """A hand's real robot: motor ids, angle mapping, control settings, safety limits."""

    driver: Annotated[str, Field(min_length=1)] = "dynamixel"
    """The robot plugin scheme (``dynamixel``) a ``--robot`` URI must name for this hand."""
    baud: Annotated[int, Field(gt=0)] = 4_000_000
    ids: Annotated[list[Annotated[int, Field(ge=0, le=252)]], Field(min_length=1)]
    """Motor id of each joint, in the hand file's joint order."""
    zero_offset: float | list[float] = 0.0
    """[rad] the motor angle at joint angle 0: one value for all joints or one per joint."""
    direction: Literal[1, -1] | list[Literal[1, -1]] = 1
    """+1 where the motor turns with the joint axis, -1 against it: one value or one per joint."""
    operating_mode: Literal["position", "extended_position", "current_based_position"] = "current_based_position"
    gains: Gains = Gains()
    current_limit_ma: Annotated[float, Field(gt=0, le=10_000)] = 350.0
    """[mA] written as the motors' Current Limit and Goal Current: the most current (torque) a finger may use."""
    safety: Safety = Safety()

    @field_validator("ids")
    @classmethod
    def _unique_ids(cls, ids: list[int]) -> list[int]:
        return unique(ids, "motor id")

    @model_validator(mode="after")
    def _per_joint_lengths(self) -> RobotConfig:
        for name in ("zero_offset", "direction"):
            value = getattr(self, name)
            if isinstance(value, list) and len(value) != len(self.ids):
                raise ValueError(f"{name} has {len(value)} values for {len(self.ids)} motor ids; give one value "
                                 "or one per id")
        return self

    @property
    def mode_value(self) -> int:
        """The Operating Mode register value (3, 4 or 5)."""
        return OPERATING_MODES[self.operating_mode]

    def offsets(self) -> list[float]:
        """[rad] the zero offset of each joint."""
        return list(self.zero_offset) if isinstance(self.zero_offset, list) else [self.zero_offset] * len(self.ids)

    def directions(self) -> list[int]:
        return list(self.direction) if isinstance(self.direction, list) else [self.direction] * len(self.ids)

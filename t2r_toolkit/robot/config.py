"""A hand's ``[robot]`` section checked against the hand it belongs to (the section's model is
`t2r_toolkit.hands.robot_section`, part of the hand file)."""

from __future__ import annotations

import math

from t2r_toolkit.errors import ConfigError
from t2r_toolkit.hands.robot_section import OPERATING_MODES, Gains, RobotConfig, Safety
from t2r_toolkit.hands.spec import HandSpec

__all__ = ["OPERATING_MODES", "Gains", "RobotConfig", "Safety", "check_robot_section", "robot_config"]


def check_robot_section(config: RobotConfig, hand: HandSpec) -> None:
    """Raise a `ConfigError` naming the hand file unless this section fits ``hand`` (one id per joint, known
    joint names in the gain overrides, finite offsets)."""
    file = hand.file.name
    if len(config.ids) != hand.dof:
        raise ConfigError(file, "robot.ids", f"{len(config.ids)} motor ids for the {hand.dof} joints of "
                          f"{hand.name!r}; give one id per joint, in the order of `joints`")
    for joint in config.gains.joints:
        if joint not in hand.joints:
            raise ConfigError(file, f"robot.gains.joints.{joint}",
                              f"no joint {joint!r} in `joints`; valid: {', '.join(hand.joints)}")
    if not all(math.isfinite(v) for v in config.offsets()):
        raise ConfigError(file, "robot.zero_offset", "must be finite [rad]")


def robot_config(hand: HandSpec) -> RobotConfig:
    """The ``[robot]`` section of ``hand``, checked against it; a `ConfigError` when the hand file has none."""
    config = hand.robot
    if config is None:
        raise ConfigError(hand.file.name, "robot", f"hand {hand.name!r} has no [robot] section: its motors are "
                          "unknown (see docs/real-robot.md)")
    check_robot_section(config, hand)
    return config

"""The [robot] section of the hand file: LEAP's values, and mistakes reported by file and field."""

from __future__ import annotations

import math
import tomllib

import pytest
from conftest import LEAP_TOML

from t2r_toolkit.errors import ConfigError
from t2r_toolkit.hands.spec import parse_hand_spec
from t2r_toolkit.robot.config import robot_config


def _leap_raw() -> dict:
    return tomllib.loads(LEAP_TOML.read_text())


def test_leap_ships_the_reference_bus_settings(leap):
    cfg = robot_config(leap)
    assert cfg.driver == "dynamixel" and cfg.baud == 4_000_000
    assert cfg.ids == list(range(16)) and cfg.mode_value == 5
    assert cfg.offsets() == [math.pi] * 16 and cfg.directions() == [1] * 16
    assert cfg.current_limit_ma == 350
    assert cfg.gains.of("0") == (450, 0, 150) and cfg.gains.of("8") == (450, 0, 150)
    assert cfg.gains.of("1") == (600, 0, 200) and cfg.gains.of("12") == (600, 0, 200)


def _parse(raw: dict):
    return parse_hand_spec(raw, LEAP_TOML)


def test_unknown_key_lists_the_valid_ones():
    raw = _leap_raw()
    raw["robot"]["baudrate"] = 1_000_000
    with pytest.raises(ConfigError) as err:
        _parse(raw)
    assert str(err.value).startswith("leap_right.toml: robot.baudrate: unknown key; expected one of: driver, baud, ids")


def test_per_joint_lists_must_match_the_ids():
    raw = _leap_raw()
    raw["robot"]["direction"] = [1, -1]
    with pytest.raises(ConfigError, match=r"robot: direction has 2 values for 16 motor ids"):
        _parse(raw)


def test_duplicate_id_and_watchdog_order_are_refused():
    raw = _leap_raw()
    raw["robot"]["ids"][3] = 2
    with pytest.raises(ConfigError, match=r"robot.ids: motor id 2 is listed twice"):
        _parse(raw)
    raw = _leap_raw()
    raw["robot"]["safety"]["torque_off_after_s"] = 0.1
    with pytest.raises(ConfigError, match=r"robot.safety: torque_off_after_s \(0.1\) must be longer than hold_after_s"):
        _parse(raw)


def test_ids_are_checked_against_the_joints():
    raw = _leap_raw()
    raw["robot"]["ids"] = list(range(15))
    spec = _parse(raw)
    with pytest.raises(ConfigError, match=r"leap_right.toml: robot.ids: 15 motor ids for the 16 joints of 'leap"):
        robot_config(spec)
    raw = _leap_raw()
    raw["robot"]["gains"]["joints"]["16"] = {"p": 10}
    with pytest.raises(ConfigError, match=r"robot.gains.joints.16: no joint '16' in `joints`"):
        robot_config(_parse(raw))


def test_a_hand_without_robot_section():
    raw = _leap_raw()
    del raw["robot"]
    with pytest.raises(ConfigError, match=r"leap_right.toml: robot: hand 'leap_right' has no \[robot\] section"):
        robot_config(_parse(raw))

"""Fixtures for the robot tests: the LEAP hand spec and its emulated Dynamixel bus on a pseudo-terminal."""

from __future__ import annotations

import pytest

from t2r_toolkit.robot.emulator import DynamixelBusEmulator


@pytest.fixture(scope="session")
def leap():
    from t2r_toolkit.plugins import get_plugins

    return get_plugins().hands.get("leap")


@pytest.fixture
def bus(leap):
    """LEAP's 16 motors on a pty, every joint at 0 rad; stopped after the test."""
    emulator = DynamixelBusEmulator.for_hand(leap)
    emulator.start()
    yield emulator
    emulator.stop()


@pytest.fixture
def robot(leap, bus):
    from t2r_toolkit.robot.base import open_robot

    return open_robot(f"dynamixel:{bus.address}", leap)

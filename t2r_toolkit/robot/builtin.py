"""The built-in robot: Dynamixel buses (the LEAP hand), registered through the same hook as any robot plugin."""

from __future__ import annotations

from t2r_toolkit.hookspecs import hookimpl

# scheme -> "module:Class"; resolved only when a robot is opened, so listing imports nothing heavy.
ROBOTS = {"dynamixel": "t2r_toolkit.robot.dynamixel:DynamixelRobot"}


@hookimpl
def t2r_robots(register):
    for scheme, factory in ROBOTS.items():
        register(scheme, factory)

"""Built-in sensor drivers and tactile layouts, registered through the public hooks."""

from __future__ import annotations

from importlib.resources import files

from t2r_toolkit.hookspecs import hookimpl

# scheme -> "module:Class"; resolved only when a source is opened, so listing imports nothing heavy.
DRIVERS = {
    "camera": "t2r_toolkit.sensors.camera:CameraDriver",
    "juqiao": "t2r_toolkit.sensors.juqiao:JuqiaoDriver",
    "twintac": "t2r_toolkit.sensors.lines:TwinTacDriver",
    "fsr": "t2r_toolkit.sensors.lines:FsrDriver",
    "manus": "t2r_toolkit.sensors.manus:ManusDriver",
    "pose": "t2r_toolkit.sensors.pose:PoseStreamDriver",
    "pose-dir": "t2r_toolkit.sensors.pose:PoseDirDriver",
    "replay": "t2r_toolkit.sensors.replay:ReplayDriver",
    "synthetic": "t2r_toolkit.synth.driver:SyntheticDriver",
}

LAYOUTS = ("juqiao_right.toml", "juqiao_left.toml")


@hookimpl
def t2r_sensor_drivers(register):
    for scheme, factory in DRIVERS.items():
        register(scheme, factory)


@hookimpl
def t2r_tactile_layouts(register):
    folder = files("t2r_toolkit.sensors") / "layouts"
    for name in LAYOUTS:
        register(folder / name)

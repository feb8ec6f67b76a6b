"""The built-in retargeters, registered through the same hook as a plugin's."""

from __future__ import annotations

from typing import TYPE_CHECKING

from t2r_toolkit.hookspecs import hookimpl

if TYPE_CHECKING:  # the IK (mink) loads on first use, not when the plugin registers
    pass
from t2r_toolkit.retarget.kinematic import KinematicRetargeter, contact_retargeter


@hookimpl
def t2r_retargeters(register):
    register("kinematic", KinematicRetargeter)
    register("kinematic:contact", contact_retargeter)

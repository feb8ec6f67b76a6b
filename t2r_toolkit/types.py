"""Frozen dataclasses passed between stages.

Conventions (see ``docs/concepts.md``): metres, seconds, radians, newtons; quaternions
wxyz; poses are 7-vectors ``[x y z qw qx qy qz]``. Every sensor frame carries two
clocks: ``t_device`` [s], the device's own timestamp (NaN when the device sends
none), and ``t_host`` [s], `time.time()` when the host received it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Frame:
    """Base of every timestamped sensor frame."""

    t_device: float
    """Device timestamp [s]; NaN when the device sends none."""
    t_host: float
    """Host receive time, `time.time()` [s]."""

    @property
    def t(self) -> float:
        """The best timestamp: the device's when it has one, else the host's."""
        return self.t_host if math.isnan(self.t_device) else self.t_device  # math: np.isnan costs ~1 us a call


@dataclass(frozen=True)
class TaxelFrame(Frame):
    """One sample of a tactile glove (Juqiao): 256 raw taxel slots."""

    taxels: np.ndarray
    """(256,) uint8, slot i (0-based) = vendor slot i+1; 0-255 maps to about 0-350 N."""
    sensor_type: int = 2
    """0x01 left hand, 0x02 right hand, 0x03 left foot, 0x04 right foot, 0x05 whole body."""
    imu_wxyz: np.ndarray | None = None
    """(4,) float, the glove IMU orientation, wxyz."""


@dataclass(frozen=True)
class HandMotionFrame(Frame):
    """One sample of hand motion (MANUS or any hand tracker)."""

    wrist: np.ndarray
    """(7,) pose of the operator (wrist) frame in the world, [x y z qw qx qy qz]."""
    keypoints: np.ndarray
    """(21, 3) [m] MANO-order keypoints in the operator frame (keypoint 0 = wrist = origin)."""
    side: str = "right"
    ergonomics: np.ndarray | None = None
    """(20,) [deg] MANUS ergonomics angles when the source sends them."""


@dataclass(frozen=True)
class ObjectPoseFrame(Frame):
    """One object pose from a tracker (FoundationPose), fused to the world frame."""

    pose: np.ndarray
    """(7,) T_world_obj as [x y z qw qx qy qz]."""
    object_id: str = "object"


@dataclass(frozen=True)
class ChannelsFrame(Frame):
    """One sample of a multi-channel robot sensor (TwinTac fingertips, FSRs), native units."""

    channels: np.ndarray
    """(N,) float, raw values in the device's native units."""


@dataclass(frozen=True)
class JointsFrame(Frame):
    """Robot joint state (e.g. the LEAP Dynamixel bus)."""

    position: np.ndarray
    """(dof,) [rad] in the hand file's joint order."""
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None


@dataclass(frozen=True)
class ImageFrame(Frame):
    """One camera image, compressed (JPEG or PNG) as the camera or its driver delivered it."""

    data: bytes = field(repr=False)
    """The encoded image."""
    format: str
    """``jpeg`` or ``png``."""
    width: int
    """[px]"""
    height: int
    """[px]"""
    camera: str = "camera"
    """The camera's name: its topics are ``/camera/<name>/image`` and ``/camera/<name>/calibration``."""
    intrinsics: tuple[float, float, float, float] | None = None
    """``(fx, fy, cx, cy)`` [px] of the undistorted pinhole image (OpenCV convention); None: not calibrated."""


@dataclass
class DriverStats:
    """What a driver counted; shown by ``t2r sensors probe`` and stored with recordings."""

    frames: int = 0
    bytes: int = 0
    dropped: int = 0
    """Frames the device sent that could not be used (incomplete, unmatched halves, ...)."""
    corrupt: int = 0
    """Malformed packets or lines."""
    resyncs: int = 0
    out_of_order: int = 0
    duplicates: int = 0
    reanchors: int = 0
    """Jumps of a frame id or device clock (a tracker restart) after which the stream was followed again."""
    errors: dict[str, int] = field(default_factory=dict)
    """Counts per reason, e.g. ``{"garbage bytes": 3, "not a rigid transform": 1}``."""
    last_error: str | None = None

    def count(self, reason: str, attr: str | None = None) -> None:
        """Count one problem under ``reason`` (and in the counter ``attr``, if given)."""
        self.errors[reason] = self.errors.get(reason, 0) + 1
        self.last_error = reason
        if attr is not None:
            setattr(self, attr, getattr(self, attr) + 1)

    def as_dict(self) -> dict:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}

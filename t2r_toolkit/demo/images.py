"""Camera images in a demonstration: Foxglove's ``CompressedImage`` and ``CameraCalibration`` beside the raw arrays.

    out.write_frame(ImageFrame(t_device, t_host, data=jpeg, format="jpeg", width=320, height=240,
                               intrinsics=(fx, fy, cx, cy)))               # DemoWriter: both topics below
    cams = camera_images(read_demo("grasp.mcap"))                           # {"camera": CameraImages}
    cams["camera"].rgb(k)                                                   # (240, 320, 3) uint8, image k

Topics of a camera named ``NAME`` (the image's ``frame_id`` is ``NAME``: x right, y down, z forward, OpenCV's axes):

- ``/camera/NAME/image``: ``foxglove.CompressedImage`` (JPEG or PNG as the driver delivered it), one per frame;
- ``/camera/NAME/calibration``: ``foxglove.CameraCalibration`` (width, height, ``K``, ``P``; no distortion: the
  image is an undistorted pinhole one), with every image of a calibrated camera, so Foxglove's image panel and 3D
  panel find it from any point of the recording.

Both are protobuf (the schemas come from the ``foxglove-sdk`` package, `t2r_toolkit.demo.foxglove`), so Foxglove shows
the camera. The clocks are MCAP's: ``log_time`` the host time, ``publish_time`` the device time (the host time when
the camera sends none, which reads back as NaN); the message's own ``timestamp`` is the device time, else the host's.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np

from t2r_toolkit.demo.format import DemoError
from t2r_toolkit.demo.foxglove import require_messages, schema_of, stamp
from t2r_toolkit.demo.model import Demo, EncodedStream
from t2r_toolkit.types import ImageFrame

IMAGE_TOPIC = "/camera/{}/image"
CALIBRATION_TOPIC = "/camera/{}/calibration"
FORMATS = ("jpeg", "png")
IMAGE_SCHEMA = "foxglove.CompressedImage"
CALIBRATION_SCHEMA = "foxglove.CameraCalibration"


def calibration_matrices(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> dict:
    """The ``CameraCalibration`` fields of an undistorted pinhole camera: K (3x3), R = I, P = [K | 0] (3x4)."""
    return {"width": int(width), "height": int(height), "distortion_model": "plumb_bob", "D": [0.0] * 5,
            "K": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0], "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "P": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]}


def image_messages(frame: ImageFrame) -> list[tuple[str, tuple[str, str, bytes], bytes]]:
    """(topic, schema (name, encoding, data), payload) of the messages an `ImageFrame` is written as."""
    if frame.format not in FORMATS:
        raise DemoError(f"camera {frame.camera!r}: image format {frame.format!r}; expected {', '.join(FORMATS)}")
    if not frame.camera or "/" in frame.camera:
        raise DemoError(f"camera name {frame.camera!r}: expected a non-empty name without '/'")
    m = require_messages()
    t = frame.t_host if np.isnan(frame.t_device) else frame.t_device
    image = m.CompressedImage(timestamp=stamp(t), frame_id=frame.camera, data=bytes(frame.data), format=frame.format)
    out = [(IMAGE_TOPIC.format(frame.camera), schema_of(m.CompressedImage), image.encode())]
    if frame.intrinsics is not None:
        fx, fy, cx, cy = (float(v) for v in frame.intrinsics)
        calibration = m.CameraCalibration(timestamp=stamp(t), frame_id=frame.camera,
                                          **calibration_matrices(frame.width, frame.height, fx, fy, cx, cy))
        out.append((CALIBRATION_TOPIC.format(frame.camera), schema_of(m.CameraCalibration), calibration.encode()))
    return out


def decode_image(data: bytes, where: str = "image") -> np.ndarray:
    """(H, W, 3) uint8 RGB of a JPEG or PNG; a `DemoError` naming ``where`` when it is not one."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as img:
            return np.asarray(img.convert("RGB"))
    except (UnidentifiedImageError, OSError) as exc:
        raise DemoError(f"{where}: not a readable JPEG or PNG ({exc})") from None


@dataclass(frozen=True, eq=False)
class CameraImages:
    """One recorded camera: its N images (decoded on demand) and its calibration."""

    name: str
    stream: EncodedStream
    width: int
    height: int
    intrinsics: tuple[float, float, float, float] | None
    """``(fx, fy, cx, cy)`` [px] from the first calibration message, or None (an uncalibrated camera)."""

    @property
    def t(self) -> np.ndarray:
        """(N,) [s] the best clock of each image (`t2r_toolkit.demo.model.best_clock`)."""
        return self.stream.t

    def __len__(self) -> int:
        return len(self.stream)

    def rgb(self, i: int) -> np.ndarray:
        """(height, width, 3) uint8 RGB of image ``i``."""
        msg = self.stream.decode(i)
        return decode_image(msg.data, f"{self.stream.topic} message {i}")

    def nearest(self, t: np.ndarray) -> np.ndarray:
        """(M,) int: the image closest in time to each of ``t`` (M,) [s]."""
        ts = self.t
        right = np.clip(np.searchsorted(ts, t), 1, len(ts) - 1) if len(ts) > 1 else np.zeros(len(t), int)
        if len(ts) < 2:
            return right
        left = right - 1
        return np.where(np.abs(ts[left] - t) <= np.abs(ts[right] - t), left, right)


def camera_images(demo: Demo) -> dict[str, CameraImages]:
    """The recorded cameras of ``demo`` by name (`IMAGE_TOPIC` channels), each with its calibration when recorded."""
    out = {}
    for topic, stream in demo.encoded.items():
        parts = topic.split("/")
        if len(parts) != 4 or parts[1] != "camera" or parts[3] != "image" or stream.schema_name != IMAGE_SCHEMA:
            continue
        name = parts[2]
        if not len(stream):
            continue
        first = decode_image(stream.decode(0).data, f"{demo.path or 'demo'}: {topic} message 0")
        height, width = first.shape[:2]
        intrinsics = None
        calib = demo.encoded.get(CALIBRATION_TOPIC.format(name))
        if calib is not None and len(calib) and calib.schema_name == CALIBRATION_SCHEMA:
            K = list(calib.decode(0).K)
            intrinsics = (K[0], K[4], K[2], K[5])
        out[name] = CameraImages(name, stream, width, height, intrinsics)
    return out

"""Cameras: ``camera:/dev/video0`` (a V4L2 device, through OpenCV) or ``camera:FOLDER`` (a folder of image files).

Both yield `ImageFrame` s (JPEG or PNG bytes), which a recording writes as Foxglove's ``CompressedImage`` with its
``CameraCalibration`` (`t2r_toolkit.demo.images`), so Foxglove shows the camera and ``t2r export`` finds it:

    t2r sensors record "camera:/dev/video0?fx=615&fy=615&cx=320&cy=240" manus:tcp://127.0.0.1:8000 --out grasp.mcap \\
        --meta T_world_cam=calib/T_world_cam.txt
    t2r sensors record "camera:run/rgb?rate=30&calibration=run/cam_K.json" --out grasp.mcap

Options (on the URI or as keywords):

- ``name`` (``camera``): the camera's name, its topics ``/camera/NAME/image`` and ``/camera/NAME/calibration``;
- intrinsics [px] of the (undistorted) images: ``fx fy cx cy``, or ``calibration=FILE``, a JSON object with them
  (and ``width``, ``height``, which must match the images), a ``{"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]}``,
  or a text file with the 3x3 ``K`` (FoundationPose's ``cam_K.txt``); without them the camera is recorded
  uncalibrated (no calibration topic) and a warning says so;
- a device: ``width``, ``height``, ``fps`` (asked of the device; what it gives is recorded), ``format`` (``jpeg``
  or ``png``) and ``quality`` (90, JPEG) of the encoding;
- a folder (``.jpg``, ``.jpeg``, ``.png`` files, as FoundationPose's ``rgb/000123.png``): read in frame-id order,
  the frame id of ``000123.png`` is 123 (a non-numeric stem: its place in name order), with ``t_device = start +
  frame_id / rate``; ``rate`` [Hz] (30), ``start`` [s] (0); ``realtime`` (false) paces the files at ``rate``. Files
  are passed on as they are (JPEG or PNG, not re-encoded); one that is not an image, or of another size than the
  first, is counted in ``stats`` and skipped.

The frame the camera's images are in is its ``name``: x right, y down, z forward (OpenCV). Where it sits in the
world is the recording's ``T_world_cam`` metadata (the extrinsic calibration, as for the object tracker).
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.sensors.base import DeviceGone, Driver, SensorError, truthy
from t2r_toolkit.types import ImageFrame

log = logging.getLogger(__name__)

SUFFIXES = (".jpg", ".jpeg", ".png")
INSTALL = "pip install 't2r-toolkit[camera]'"


def require_cv2():
    try:
        import cv2
    except ImportError:
        raise SensorError(f"camera devices need OpenCV: {INSTALL}") from None
    return cv2


def load_intrinsics(options: dict[str, Any], where: str) -> tuple[tuple[float, float, float, float] | None,
                                                                   tuple[int, int] | None]:
    """((fx, fy, cx, cy) or None, (width, height) the calibration is for, or None) from a driver's options."""
    keys = ("fx", "fy", "cx", "cy")
    given = [k for k in keys if k in options]
    if given and "calibration" in options:
        raise SensorError(f"{where}: give fx fy cx cy or calibration=FILE, not both")
    if given:
        if len(given) < 4:
            raise SensorError(f"{where}: intrinsics need all of fx fy cx cy [px]; missing "
                              f"{', '.join(k for k in keys if k not in given)}")
        values = _floats([options[k] for k in keys], where)
        return _checked(values, where), None
    if "calibration" not in options:
        return None, None
    path = Path(str(options["calibration"]))
    if not path.is_file():
        raise SensorError(f"{where}: calibration: no such file {str(path)!r}")
    size = None
    try:
        if path.suffix == ".json":
            raw = json.loads(path.read_text())
            if not isinstance(raw, dict):
                raise ValueError("expected a JSON object")
            if "K" in raw:
                K = np.asarray(raw["K"], float).reshape(3, 3)
                values = [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]
            else:
                missing = [k for k in keys if k not in raw]
                if missing:
                    raise ValueError(f"no {', '.join(missing)} (keys: {', '.join(raw) or 'none'})")
                values = [raw[k] for k in keys]
            if "width" in raw and "height" in raw:
                size = (int(raw["width"]), int(raw["height"]))
        else:
            K = np.loadtxt(path).reshape(3, 3)
            values = [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]
    except (OSError, ValueError, TypeError) as exc:
        raise SensorError(f"{path}: cannot read the camera intrinsics: {exc}; expected {{fx, fy, cx, cy}} [px], "
                          "{\"K\": 3x3} or a 3x3 K matrix") from None
    return _checked(_floats(values, str(path)), str(path)), size


def _floats(values, where: str) -> list[float]:
    try:
        return [float(v) for v in values]
    except (TypeError, ValueError):
        raise SensorError(f"{where}: intrinsics {values!r}: expected numbers [px]") from None


def _checked(values: list[float], where: str) -> tuple[float, float, float, float]:
    fx, fy, cx, cy = values
    if not (fx > 0 and fy > 0 and math.isfinite(cx) and math.isfinite(cy)):
        raise SensorError(f"{where}: intrinsics fx={fx} fy={fy} cx={cx} cy={cy}: focal lengths must be > 0 px")
    return fx, fy, cx, cy


def image_size(data: bytes) -> tuple[str, int, int] | None:
    """(format, width, height) of JPEG or PNG bytes from their header, or None when they are neither."""
    import io

    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as img:
            fmt = {"JPEG": "jpeg", "PNG": "png"}.get(img.format or "")
            return None if fmt is None else (fmt, img.width, img.height)
    except (UnidentifiedImageError, OSError):
        return None


class CameraDriver(Driver):
    """``camera:DEVICE`` or ``camera:FOLDER`` (see the module docstring)."""

    scheme = "camera"
    kind = "camera"

    def __init__(self, target: str, **options: Any):
        super().__init__(target, **options)
        self.name = str(options.get("name", "camera"))
        if not self.name or "/" in self.name:
            raise SensorError(f"{self.uri}: name {self.name!r}: expected a non-empty name without '/'")
        self.intrinsics, self._calibrated_size = load_intrinsics(options, self.uri)
        self.format = str(options.get("format", "jpeg")).lower()
        if self.format not in ("jpeg", "png"):
            raise SensorError(f"{self.uri}: format {self.format!r}: expected jpeg or png")
        self.quality = int(options.get("quality", 90))
        self.rate = float(options.get("rate", 30.0))
        if not self.rate > 0:
            raise SensorError(f"{self.uri}: rate must be positive, got {self.rate}")
        self.start = float(options.get("start", 0.0))
        self.realtime = truthy(options.get("realtime", False))
        self._files: list[Path] = []
        self._capture: Any = None
        self._size: tuple[int, int] | None = None
        self._index = 0
        self._next_wall = 0.0

    @property
    def is_folder(self) -> bool:
        return Path(self.target).is_dir()

    def _open_device(self) -> None:
        if self.is_folder:
            self._files = sorted((p for p in Path(self.target).iterdir() if p.suffix.lower() in SUFFIXES),
                                 key=_frame_key)
            if not self._files:
                raise SensorError(f"{self.uri}: no {', '.join(SUFFIXES)} files in the folder {self.target!r}")
        else:
            self._capture = self._open_capture()
        self._index = 0
        self._size = self._first_size()
        if self._calibrated_size is not None and self._size is not None and self._calibrated_size != self._size:
            (cw, ch), (w, h) = self._calibrated_size, self._size
            self._close_device()
            raise SensorError(f"{self.uri}: the calibration is for {cw} x {ch} px images, the camera's are {w} x {h} px")
        self._next_wall = time.monotonic()
        self.reset_order()
        if self.intrinsics is None:
            log.warning("%s: no intrinsics (fx fy cx cy or calibration=FILE): recorded without a calibration, "
                        "which t2r export needs to place the camera", self.uri)

    def _open_capture(self):
        cv2 = require_cv2()
        device: int | str = int(self.target) if self.target.isdigit() else self.target
        if isinstance(device, str) and not Path(device).exists():
            raise SensorError(f"{self.uri}: no such camera device or folder {self.target!r}")
        capture = cv2.VideoCapture(device, cv2.CAP_V4L2)
        if not capture.isOpened():
            capture.release()
            raise SensorError(f"{self.uri}: OpenCV cannot open {self.target!r} as a V4L2 camera")
        for option, prop in (("width", cv2.CAP_PROP_FRAME_WIDTH), ("height", cv2.CAP_PROP_FRAME_HEIGHT),
                             ("fps", cv2.CAP_PROP_FPS)):
            if option in self.options:
                capture.set(prop, float(self.options[option]))
        return capture

    def _first_size(self) -> tuple[int, int] | None:
        """(width, height) of the first image file, or of the device's frames."""
        if self._capture is not None:
            cv2 = require_cv2()
            w, h = (int(self._capture.get(p)) for p in (cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT))
            return (w, h) if w > 0 and h > 0 else None
        for path in self._files:
            try:
                info = image_size(path.read_bytes())
            except OSError:
                continue
            if info is not None:
                return info[1], info[2]
        return None

    def _close_device(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None
        self._files = []

    def _read(self, timeout: float | None) -> ImageFrame | None:
        return self._read_file(timeout) if self._capture is None else self._read_device()

    def _read_device(self) -> ImageFrame:
        cv2 = require_cv2()
        ok, bgr = self._capture.read()
        t_host = time.time()
        if not ok or bgr is None:
            raise DeviceGone(f"{self.target}: no frame from the camera")
        ms = self._capture.get(cv2.CAP_PROP_POS_MSEC)
        ext, params = (".jpg", [cv2.IMWRITE_JPEG_QUALITY, self.quality]) if self.format == "jpeg" else (".png", [])
        ok, encoded = cv2.imencode(ext, bgr, params)
        if not ok:
            self.stats.count("cannot encode the image", "dropped")
            return None
        data = encoded.tobytes()
        self.stats.bytes += len(data)
        height, width = bgr.shape[:2]
        return self._frame(data, self.format, width, height, ms / 1000.0 if ms > 0 else math.nan, t_host)

    def _read_file(self, timeout: float | None) -> ImageFrame | None:
        while True:
            if self._index >= len(self._files):
                raise StopIteration
            if self.realtime:
                wait = self._next_wall - time.monotonic()
                if timeout is not None and wait > timeout:
                    time.sleep(max(0.0, timeout))
                    return None
                if wait > 0:
                    time.sleep(wait)
                self._next_wall = max(self._next_wall, time.monotonic() - 1.0 / self.rate) + 1.0 / self.rate
            path, i = self._files[self._index], self._index
            self._index += 1
            try:
                data = path.read_bytes()
            except OSError as exc:
                self.stats.count("unreadable image file", "corrupt")
                log.debug("%s: %s: %s", self.uri, path.name, exc)
                continue
            info = image_size(data)
            if info is None:
                self.stats.count("not a JPEG or PNG image", "corrupt")
                log.debug("%s: %s: not a JPEG or PNG image", self.uri, path.name)
                continue
            self.stats.bytes += len(data)
            frame_id = _frame_key(path)[0]
            frame_id = i if frame_id == math.inf else frame_id
            frame = self._frame(data, info[0], info[1], info[2], self.start + frame_id / self.rate, time.time())
            if frame is not None:
                return frame

    def _frame(self, data: bytes, fmt: str, width: int, height: int, t_device: float, t_host: float):
        if self._size is None:
            self._size = (width, height)
        elif (width, height) != self._size:
            self.stats.count("image size changed", "dropped")
            return None
        return ImageFrame(t_device=t_device, t_host=t_host, data=data, format=fmt, width=width, height=height,
                          camera=self.name, intrinsics=self.intrinsics)


def _frame_key(path: Path) -> tuple[float, str]:
    try:
        return float(int(path.stem)), path.name
    except ValueError:
        return math.inf, path.name

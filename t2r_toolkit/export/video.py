"""Encoding rendered frames into the MP4 files of a LeRobot dataset, with PyAV (the ``export`` extra).

    with VideoWriter(path, fps=30, width=320, height=240) as video:    # AV1 (SVT-AV1) when PyAV has it
        video.write(rgb)                                               # (240, 320, 3) uint8, frame k at k / fps
    video.info                                                         # LeRobot's ``video.*`` feature info

AV1 is what LeRobot writes and decodes by default (``libsvtav1``, yuv420p, a key frame every 2 frames so that
random access decodes at most one extra frame); PyAV's wheels include SVT-AV1. Without an AV1 encoder the writer
falls back to H.264 (``libx264``), which LeRobot's decoders (torchcodec, PyAV) read as well, and logs a warning.
"""

from __future__ import annotations

import logging
import os
from fractions import Fraction
from pathlib import Path
from typing import Self

import numpy as np

from t2r_toolkit.errors import T2RError

log = logging.getLogger(__name__)

AV1_ENCODERS = ("libsvtav1", "libaom-av1")
FALLBACK_ENCODERS = ("libx264",)
INSTALL = "pip install 't2r-toolkit[export]' (PyAV), or export with --no-video"


class VideoError(T2RError):
    """No PyAV, or no encoder for the requested codec."""


def require_av():
    try:
        import av
    except ImportError:
        raise VideoError(f"writing videos needs PyAV: {INSTALL}") from None
    return av


def encoder_name(codec: str = "auto") -> str:
    """The PyAV encoder for ``codec``: ``auto`` (AV1, else H.264) or an encoder name such as ``libsvtav1``."""
    av = require_av()
    available = []
    for name in (AV1_ENCODERS + FALLBACK_ENCODERS) if codec == "auto" else (codec,):
        try:
            av.codec.Codec(name, "w")
        except av.codec.codec.UnknownCodecError:
            log.debug("PyAV has no encoder %s", name)
            continue
        available.append(name)
    if not available:
        raise VideoError(f"PyAV {av.__version__} has no encoder {codec!r}" if codec != "auto" else
                         f"PyAV {av.__version__} has no AV1 ({', '.join(AV1_ENCODERS)}) or H.264 encoder")
    if codec == "auto" and available[0] not in AV1_ENCODERS:
        log.warning("PyAV has no AV1 encoder: writing H.264 (%s), which LeRobot decodes too", available[0])
    return available[0]


class VideoWriter:
    """One MP4 of RGB frames at a constant ``fps`` (see the module docstring)."""

    def __init__(self, path: str | Path, *, fps: int, width: int, height: int, codec: str = "auto", crf: int = 30,
                 gop: int = 2):
        av = require_av()
        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its configuration on stderr: errors only
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.encoder = encoder_name(codec)
        self.fps, self.width, self.height = int(fps), int(width), int(height)
        options = {"g": str(gop), "crf": str(crf)}
        if self.encoder == "libsvtav1":
            options["preset"] = "11"  # SVT-AV1's fastest general preset (12 maps to 11)
        elif self.encoder == "libx264":
            options["preset"] = "veryfast"
        self._av = av
        self._out = av.open(str(self.path), "w")
        self._stream = self._out.add_stream(self.encoder, rate=self.fps, options=options)
        self._stream.width, self._stream.height, self._stream.pix_fmt = self.width, self.height, "yuv420p"
        self._time_base = Fraction(1, self.fps)  # frame k at k / fps; the muxer picks the stream's own time base
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        if rgb.shape != (self.height, self.width, 3):
            raise VideoError(f"{self.path}: frame of shape {rgb.shape}, expected ({self.height}, {self.width}, 3)")
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        frame.pts = self.frames
        frame.time_base = self._time_base
        self._out.mux(self._stream.encode(frame))
        self.frames += 1

    def close(self) -> None:
        if self._out is not None:
            self._out.mux(self._stream.encode(None))
            self._out.close()
            self._out = None

    def abort(self) -> None:
        """Close and delete the file (an episode that failed half way)."""
        try:
            self.close()
        finally:
            self.path.unlink(missing_ok=True)

    @property
    def info(self) -> dict:
        """The ``info`` of the video feature in ``meta/info.json``, as LeRobot writes it."""
        codec = self._av.codec.Codec(self.encoder, "w").canonical_name if self._av else self.encoder
        return {"video.height": self.height, "video.width": self.width, "video.codec": codec,
                "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": self.fps,
                "video.channels": 3, "has_audio": False}

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

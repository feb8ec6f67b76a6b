"""Frame processors: a real camera frame of a demonstration -> a robot-ready frame (the human hand replaced by the
rendered robot hand), the paper's SAM + ProPainter + compositing step (``docs/export.md``).

    processor = build_processor("classical")                       # any registered name (`t2r plugins`)
    for frame in frames:                                           # CameraFrame, in time order
        for out in processor.process(frame):                       # 0 or more finished frames, in order
            video.write(out)                                       # (H, W, 3) uint8 RGB
    for out in processor.finish():                                 # what it still holds (a video inpainter)
        video.write(out)

A processor sees each frame once, in order, and returns the frames it has finished: one per frame for a per-frame
method, none until it has a window of frames for a video method (ProPainter), which `finish` then flushes. Over an
episode it must return exactly one output per input, in the same order, each of the input's size; the export checks
both. `StagedProcessor` splits the work into the three stages the paper names, so a plugin replaces one of them
(a SAM segmenter) and keeps the others.

Plugins register factories with the ``t2r_frame_processors`` hook (`t2r_toolkit.hookspecs`):
``register("sam", "my_plugin.sam:SamProcessor")``; ``factory(**options)`` builds the processor.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import quat_to_matrix
from t2r_toolkit.tasks.camera import Camera


class ProcessorError(T2RError):
    """A frame processor that cannot be built, or that returned frames the export cannot use."""


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """What a processor gets for frame ``index`` of an episode: the camera's image, the robot rendered from the same
    camera, and the tracked human hand and object."""

    index: int
    t: float
    """[s] the episode frame's time (the demonstration's clock)."""
    image: np.ndarray = field(repr=False)
    """(H, W, 3) uint8 RGB, the recorded camera image nearest in time, at the camera's size."""
    robot: np.ndarray = field(repr=False)
    """(H, W, 3) uint8 RGB, the simulated robot hand and object rendered from ``camera`` (the lerobot export's frame)."""
    robot_mask: np.ndarray = field(repr=False)
    """(H, W) bool, where ``robot`` shows the robot hand (not occluded by the object)."""
    camera: Camera
    """Intrinsics and ``T_world_cam`` (OpenCV axes) of the recording's camera, at the export's size."""
    keypoints_world: np.ndarray = field(repr=False)
    """(21, 3) [m] the tracked human hand's MANO keypoints in the world."""
    object_pose: np.ndarray = field(repr=False)
    """(7,) T_world_obj, the tracked object pose."""


class FrameProcessor(ABC):
    """Turns camera frames into robot-ready frames (see the module docstring)."""

    @abstractmethod
    def process(self, frame: CameraFrame) -> list[np.ndarray]:
        """The frames finished after ``frame`` arrived ((H, W, 3) uint8 RGB each, in episode order)."""

    def finish(self) -> list[np.ndarray]:
        """The frames still held at the end of an episode (then the processor starts afresh)."""
        return []


class StagedProcessor(FrameProcessor):
    """A per-frame processor in the paper's three stages: `segment` the human hand, `inpaint` it away, `composite`
    the rendered robot over the result. Override one (a SAM mask, a learned inpainter), keep the others."""

    @abstractmethod
    def segment(self, frame: CameraFrame) -> np.ndarray:
        """(H, W) bool: the human hand's pixels in ``frame.image``."""

    @abstractmethod
    def inpaint(self, frame: CameraFrame, mask: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8: ``frame.image`` with the ``mask`` pixels filled in from their surroundings."""

    def composite(self, frame: CameraFrame, background: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8: the rendered robot hand (``frame.robot`` where ``frame.robot_mask``) over
        ``background``."""
        out = background.copy()
        out[frame.robot_mask] = frame.robot[frame.robot_mask]
        return out

    def process(self, frame: CameraFrame) -> list[np.ndarray]:
        mask = self.segment(frame)
        return [self.composite(frame, self.inpaint(frame, mask))]


def build_processor(name: str, **options: Any) -> FrameProcessor:
    """The registered processor ``name`` (`t2r_toolkit.hookspecs.t2r_frame_processors`), built with ``options``."""
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.sensors.base import resolve

    factory = resolve(get_plugins()["frame_processors"].get(name))
    processor = factory(**options)
    if not isinstance(processor, FrameProcessor):
        raise ProcessorError(f"frame processor {name!r}: its factory returned a {type(processor).__name__}, not a "
                             "t2r_toolkit.export.processing.FrameProcessor")
    return processor


def check_outputs(name: str, outputs: list[np.ndarray], shape: tuple[int, int, int]) -> list[np.ndarray]:
    """``outputs`` as uint8 frames of ``shape``; a `ProcessorError` naming the processor when one is not."""
    checked = []
    for out in outputs:
        arr = np.asarray(out)
        if arr.shape != shape or arr.dtype != np.uint8:
            raise ProcessorError(f"frame processor {name!r} returned a {arr.dtype} frame of shape {arr.shape}; "
                                 f"expected uint8 {shape}")
        checked.append(arr)
    return checked


class EpisodeProcessing:
    """One episode's frames through the processor ``name``: for export frame ``k`` (at ``prepared.t[k]``), the
    recorded image nearest in time (``recorded``: `t2r_toolkit.demo.images.CameraImages`, resized to ``camera``),
    with the rendered robot and its mask, and the tracked hand and object of that frame."""

    def __init__(self, name: str, options: dict, prepared, recorded, camera: Camera):
        self.name, self.prepared, self.recorded, self.camera = name, prepared, recorded, camera
        self.processor = build_processor(name, **options)
        self.shape = (camera.height, camera.width, 3)
        self.nearest = recorded.nearest(prepared.t)
        self.returned = 0

    def frame(self, k: int, robot: np.ndarray, robot_mask: np.ndarray) -> CameraFrame:
        p = self.prepared
        image = self.recorded.rgb(int(self.nearest[k]))
        if image.shape != self.shape:
            from t2r_toolkit.sensors.camera import require_cv2

            cv2 = require_cv2()
            image = cv2.resize(image, (self.camera.width, self.camera.height), interpolation=cv2.INTER_AREA)
        wrist = p.wrist[k]
        return CameraFrame(index=k, t=float(p.t[k]), image=image, robot=robot, robot_mask=robot_mask,
                           camera=self.camera, keypoints_world=p.keypoints[k] @ quat_to_matrix(wrist[3:]).T + wrist[:3],
                           object_pose=np.asarray(p.object_pose[k]))

    def process(self, k: int, robot: np.ndarray, robot_mask: np.ndarray) -> list[np.ndarray]:
        out = check_outputs(self.name, self.processor.process(self.frame(k, robot, robot_mask)), self.shape)
        self.returned += len(out)
        return out

    def finish(self, frames: int) -> list[np.ndarray]:
        """The processor's last frames; a `ProcessorError` unless the episode got exactly ``frames``."""
        out = check_outputs(self.name, self.processor.finish(), self.shape)
        if self.returned + len(out) != frames:
            raise ProcessorError(f"{self.prepared.meta.source}: frame processor {self.name!r} returned "
                                 f"{self.returned + len(out)} frames for the episode's {frames}")
        return out

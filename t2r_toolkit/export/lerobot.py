"""`t2r export lerobot`: demonstrations -> a LeRobot v3.0 dataset of robot episodes with rendered robot frames.

    options = ExportOptions(retargeter="kinematic:contact", fps=30, video=True)
    summary = export_lerobot(["pick_1.mcap", "pick_2.mcap"], spec, "datasets/pick_leap", options)

The files, the retargeter and the video encoder are checked before anything is read; then each demonstration is
read, checked against the dataset's features, retargeted, simulated and rendered (`episode.robot_episode`), its
frames encoded as it goes (`video.VideoWriter`), and written (`dataset.DatasetWriter`). A demonstration that fails
loses only itself: the episodes before it are kept (the dataset is closed) and the error names it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import Field

from t2r_toolkit.config import StrictModel
from t2r_toolkit.demo.prepare import PreparedDemo, prepare
from t2r_toolkit.errors import T2RError
from t2r_toolkit.export.dataset import DatasetWriter, read_info
from t2r_toolkit.export.episode import ExportError, episode_cameras, robot_episode
from t2r_toolkit.export.features import IMAGE_PREFIX, robot_features
from t2r_toolkit.export.stats import ImageStats
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.retarget.registry import retargeter_needs
from t2r_toolkit.sim.objects import scene_builder
from t2r_toolkit.sim.reconstruct import CONTACT_THRESHOLD_N

log = logging.getLogger(__name__)


class ExportOptions(StrictModel):
    """How demonstrations become episodes."""

    retargeter: str = "kinematic:contact"
    """Any registered retargeter (``t2r plugins``); the object-aware kinematic one by default."""
    fps: int = Field(30, ge=1, le=1000)
    """[Hz] the control clock of the episodes (the object tracker's 30 Hz by default)."""
    video: bool = True
    """Render and encode robot frames (``observation.images.<camera>``)."""
    width: int = Field(320, ge=16, le=4096)
    """[px] width of the rendered frames; the height keeps the camera's aspect (320 x 240 for a task's camera)."""
    mode: Literal["tracked", "free"] = "tracked"
    """The object on its tracked pose (the demonstrated motion), or moved by physics (see `episode`)."""
    threshold: float = Field(CONTACT_THRESHOLD_N, ge=0.0)
    """[N] a tactile region is in contact at this net force or more."""
    codec: str = "auto"
    """PyAV encoder: ``auto`` (AV1 with SVT-AV1, else H.264), or a name such as ``libsvtav1``, ``libx264``."""
    crf: int = Field(30, ge=0, le=63)
    """Constant rate factor of the encoder (LeRobot's default 30)."""
    gop: int = Field(2, ge=1)
    """Frames between key frames (LeRobot's default 2: fast random access while training)."""
    append: bool = False
    """Add to an existing dataset with the same features (else an existing dataset is an error)."""
    processor: str = "classical"
    """The frame processor (`t2r_toolkit.export.processing`) that turns a recording's own camera images into
    robot-ready frames, when it has them: ``classical`` (built in), a plugin's, or ``none`` (the rendered frames)."""
    processor_options: dict = Field(default_factory=dict)
    """Keywords of the processor's factory (``{"margin_px": 4}``)."""


@dataclass(frozen=True)
class ExportSummary:
    root: Path
    episodes: int
    """Episodes this call added."""
    frames: int
    """Frames this call added."""
    total_episodes: int
    total_frames: int
    seconds: float
    """Wall time of the call [s]."""
    demo_seconds: float
    """Duration of the exported demonstrations [s] (frames / fps)."""

    @property
    def real_time_factor(self) -> float:
        return self.demo_seconds / self.seconds if self.seconds > 0 else float("inf")


@dataclass(frozen=True)
class _Planned:
    path: Path
    prepared: PreparedDemo
    cameras: tuple
    features: dict
    recorded: object | None = None
    """The recorded camera (`t2r_toolkit.demo.images.CameraImages`) its frames are processed from, or None."""


def _check_inputs(paths: Sequence[Path], options: ExportOptions) -> None:
    """What can be checked before any demonstration is read: the files, the retargeter, PyAV and its encoder, and
    headless OpenGL."""
    retargeter_needs(options.retargeter)
    for path in paths:
        if not path.is_file():
            raise ExportError(f"{path}: no such demonstration file")
    if options.video:
        from t2r_toolkit.export.render import check_gl
        from t2r_toolkit.export.video import encoder_name

        encoder_name(options.codec)
        check_gl()
        if options.processor != "none":
            from t2r_toolkit.plugins import get_plugins

            get_plugins()["frame_processors"].get(options.processor)  # an unknown name lists the registered ones


def _plan(path: Path, spec: HandSpec, options: ExportOptions) -> _Planned:
    """A demonstration on the control clock, its cameras and the features its episode will have."""
    from t2r_toolkit.demo.images import camera_images

    prepared = prepare(path, float(options.fps), touch=False, purpose="to export")
    recorded = camera_images(prepared.raw) if options.video else {}
    cameras = (episode_cameras(prepared.meta, scene_builder(prepared.meta), options.width, recorded)
               if options.video else ())
    source = recorded.get(cameras[0].name) if cameras and options.processor != "none" else None
    return _Planned(path, prepared, cameras, robot_features(spec, cameras, human_touch=prepared.human_touch is not None),
                    source)


def export_lerobot(demos: Sequence[str | Path], spec: HandSpec, out: str | Path, options: ExportOptions | None = None,
                   *, progress: Callable[[int, str, int, int], None] | None = None) -> ExportSummary:
    """Export ``demos`` onto ``spec`` into the dataset at ``out`` (see the module docstring).
    ``progress(demo_number, demo_name, done, total)`` reports the frames of the demonstration being exported."""
    options = options or ExportOptions()
    paths = [Path(p) for p in demos]
    if not paths:
        raise T2RError("no demonstrations to export")
    start = time.perf_counter()
    _check_inputs(paths, options)
    DatasetWriter.check_target(out, append=options.append)
    first = _plan(paths[0], spec, options)
    existing = read_info(out)
    if existing is not None:
        DatasetWriter.check_features(first.features, existing["features"], str(paths[0]), Path(out))
    writer = DatasetWriter(out, first.features, fps=options.fps, robot_type=spec.name, append=options.append)
    before_episodes, before_frames = writer.episodes, writer.frames
    seconds = 0.0
    with writer:
        for number, path in enumerate(paths, 1):
            report = None if progress is None else (lambda k, n, i=number, name=path.name: progress(i, name, k, n))
            try:
                item = first if number == 1 else _plan(path, spec, options)
                writer.check_features(item.features, writer.features, str(path), writer.root)
                episode, videos, info = _export_one(item, spec, options, writer, report)
            except T2RError as exc:
                done = writer.episodes - before_episodes
                if not done:
                    raise
                raise ExportError(f"{exc} (the {done} episode{'s' if done > 1 else ''} exported before it "
                                  f"{'are' if done > 1 else 'is'} kept in {writer.root})") from exc
            writer.add(episode.columns, task=episode.task, videos=videos, image_stats=info["stats"],
                       video_info=info["video"], extra={"t2r/source": path.name, "t2r/hand": spec.name,
                                                        "t2r/retargeter": options.retargeter, "t2r/mode": options.mode})
            seconds += episode.duration_s
            log.info("%s: %d frames -> episode %d", path, episode.frames, writer.episodes - 1)
    return ExportSummary(root=Path(out), episodes=writer.episodes - before_episodes,
                         frames=writer.frames - before_frames, total_episodes=writer.episodes,
                         total_frames=writer.frames, seconds=time.perf_counter() - start, demo_seconds=seconds)


def _export_one(item: _Planned, spec: HandSpec, options: ExportOptions, writer: DatasetWriter, progress):
    """One demonstration's episode, its frames encoded into the writer's next video files."""
    encoders, stats, files = {}, {}, {}
    try:
        if item.cameras:
            from t2r_toolkit.export.video import VideoWriter

            for cam in item.cameras:
                key = IMAGE_PREFIX + cam.name
                files[key] = writer.video_file(key)
                encoders[cam.name] = VideoWriter(files[key].path, fps=options.fps, width=cam.width,
                                                 height=cam.height, codec=options.codec, crf=options.crf,
                                                 gop=options.gop)
                stats[cam.name] = ImageStats()

        def write(name: str, frames: list) -> None:
            for rgb in frames:
                encoders[name].write(rgb)
                stats[name].add(rgb)

        processing = None
        if item.recorded is not None:
            from t2r_toolkit.export.processing import EpisodeProcessing

            processing = EpisodeProcessing(options.processor, options.processor_options, item.prepared,
                                           item.recorded, item.cameras[0])

        def on_images(k: int, images: dict, masks: dict | None) -> None:
            for name, rgb in images.items():
                write(name, [rgb] if processing is None else processing.process(k, rgb, masks[name]))

        episode = robot_episode(item.prepared, spec, retargeter=options.retargeter, mode=options.mode,
                                threshold=options.threshold, cameras=item.cameras, on_images=on_images,
                                robot_masks=processing is not None, progress=progress)
        if processing is not None:
            write(item.cameras[0].name, processing.finish(episode.frames))
        for video in encoders.values():
            video.close()
    except BaseException:
        for video in encoders.values():
            video.abort()
        raise
    info = {"stats": {IMAGE_PREFIX + n: s.stats() for n, s in stats.items()},
            "video": {IMAGE_PREFIX + n: v.info for n, v in encoders.items()}}
    return episode, files, info

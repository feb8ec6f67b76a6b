"""One demonstration's episode for `t2r export lerobot`, made the same way in the exporting process and in a Ray
worker (``--ray``, `t2r_toolkit.export.parallel`):

    planned = plan_demo(path, spec, options)                  # read onto the control clock; cameras, features
    episode, info = make_episode(planned, spec, options, {key: video_path})   # simulated, rendered, encoded

`make_episode` encodes each camera's frames into the file it is given for it: the dataset's next video file in
process, a worker's temporary file on Ray (its bytes sent back and written into the dataset by the driver).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from t2r_toolkit.demo.prepare import PreparedDemo, prepare
from t2r_toolkit.export.episode import RobotEpisode, episode_cameras, robot_episode
from t2r_toolkit.export.features import IMAGE_PREFIX, robot_features
from t2r_toolkit.export.stats import ImageStats
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.retarget.contract import Progress
from t2r_toolkit.sim.objects import scene_builder

if TYPE_CHECKING:
    from t2r_toolkit.export.lerobot import ExportOptions


@dataclass(frozen=True)
class PlannedDemo:
    path: Path
    prepared: PreparedDemo
    cameras: tuple
    features: dict
    """The features its episode will have (`features.robot_features`)."""
    recorded: object | None = None
    """The recorded camera (`t2r_toolkit.demo.images.CameraImages`) its frames are processed from, or None."""

    @property
    def video_keys(self) -> list[str]:
        """The ``observation.images.<camera>`` features, one video file each."""
        return [IMAGE_PREFIX + cam.name for cam in self.cameras]


def plan_demo(path: Path, spec: HandSpec, options: ExportOptions) -> PlannedDemo:
    """A demonstration on the control clock, its cameras and the features its episode will have."""
    from t2r_toolkit.demo.images import camera_images

    prepared = prepare(path, float(options.fps), touch=False, purpose="to export")
    recorded = camera_images(prepared.raw) if options.video else {}
    cameras = (episode_cameras(prepared.meta, scene_builder(prepared.meta), options.width, recorded)
               if options.video else ())
    source = recorded.get(cameras[0].name) if cameras and options.processor != "none" else None
    return PlannedDemo(path, prepared, cameras,
                       robot_features(spec, cameras, human_touch=prepared.human_touch is not None), source)


def make_episode(item: PlannedDemo, spec: HandSpec, options: ExportOptions, videos: dict[str, Path],
                 progress: Progress | None = None) -> tuple[RobotEpisode, dict]:
    """One demonstration's episode, each camera's frames encoded into ``videos[key]`` (every key of
    ``item.video_keys``); returns the episode and ``{"stats": {key: image stats}, "video": {key: encoding}}``. A
    failure deletes the video files it started."""
    encoders, stats = {}, {}
    try:
        if item.cameras:
            from t2r_toolkit.export.video import VideoWriter

            for cam in item.cameras:
                encoders[cam.name] = VideoWriter(videos[IMAGE_PREFIX + cam.name], fps=options.fps, width=cam.width,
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
    return episode, info

"""`t2r export lerobot`: demonstrations -> a LeRobot v3.0 dataset of robot episodes with rendered robot frames.

    options = ExportOptions(retargeter="kinematic:contact", fps=30, video=True)
    summary = export_lerobot(["pick_1.mcap", "pick_2.mcap"], spec, "datasets/pick_leap", options)

The files, the retargeter and the video encoder are checked before anything is read; then each demonstration is
read, checked against the dataset's features, retargeted, simulated and rendered (`episode.robot_episode`), its
frames encoded as it goes (`video.VideoWriter`), and written (`dataset.DatasetWriter`). A demonstration that fails
loses only itself: the episodes before it are kept (the dataset is closed) and the error names it.

With ``ray="auto"`` (``--ray``) every demonstration's episode is made by a Ray task (`parallel.episodes_on_ray`:
the same `produce.make_episode` in a worker); this process alone writes the dataset, in the order given, so the
dataset is the one the in-process path writes.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import Field

from t2r_toolkit.config import StrictModel
from t2r_toolkit.errors import T2RError
from t2r_toolkit.export.dataset import DatasetWriter, read_info
from t2r_toolkit.export.episode import ExportError
from t2r_toolkit.export.features import video_keys
from t2r_toolkit.export.produce import PlannedDemo, make_episode, plan_demo
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.retarget.registry import retargeter_needs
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


def _episodes_here(paths: Sequence[Path], spec: HandSpec, options: ExportOptions, first: PlannedDemo,
                   progress: Callable[[int, str, int, int], None] | None) -> Iterator[tuple[dict, Callable]]:
    """Per demonstration, in order: its episode's features and ``make(videos) -> (episode, info)``, which makes
    the episode here, encoding into the dataset's video files ``videos``."""
    for number, path in enumerate(paths, 1):
        report = None if progress is None else (lambda k, n, i=number, name=path.name: progress(i, name, k, n))
        item = first if number == 1 else plan_demo(path, spec, options)
        yield item.features, lambda videos, item=item, report=report: make_episode(item, spec, options, videos,
                                                                                  report)


def _episodes_on_ray(paths: Sequence[Path], spec: HandSpec, options: ExportOptions, address: str,
                     say: Callable[[str], None]) -> Iterator[tuple[dict, Callable]]:
    """As `_episodes_here`, each episode made by a Ray task; ``make`` writes its encoded videos into the files."""
    from t2r_toolkit.export.parallel import episodes_on_ray

    def made(produced):
        def make(videos: dict[str, Path]):
            for key, path in videos.items():
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(produced.videos[key])
            return produced.episode, produced.info
        return make

    for produced in episodes_on_ray(paths, spec, options, address=address, say=say):
        yield produced.features, made(produced)


def export_lerobot(demos: Sequence[str | Path], spec: HandSpec, out: str | Path, options: ExportOptions | None = None,
                   *, progress: Callable[[int, str, int, int], None] | None = None, ray: str | None = None,
                   say: Callable[[str], None] = log.info) -> ExportSummary:
    """Export ``demos`` onto ``spec`` into the dataset at ``out`` (see the module docstring).
    ``progress(demo_number, demo_name, done, total)`` reports the frames of the demonstration being exported.
    ``ray``: make every demonstration's episode as a Ray task on the cluster at this address (``auto``,
    ``local``, ``HOST:PORT``; `t2r_toolkit.export.parallel`), ``say`` getting a line as each finishes; the
    dataset is the same, written here in the order of ``demos``."""
    options = options or ExportOptions()
    paths = [Path(p) for p in demos]
    if not paths:
        raise T2RError("no demonstrations to export")
    start = time.perf_counter()
    _check_inputs(paths, options)
    DatasetWriter.check_target(out, append=options.append)
    first = plan_demo(paths[0], spec, options)
    existing = read_info(out)
    if existing is not None:
        DatasetWriter.check_features(first.features, existing["features"], str(paths[0]), Path(out))
    writer = DatasetWriter(out, first.features, fps=options.fps, robot_type=spec.name, append=options.append)
    before_episodes, before_frames = writer.episodes, writer.frames
    seconds = 0.0
    episodes = (_episodes_here(paths, spec, options, first, progress) if ray is None
                else _episodes_on_ray(paths, spec, options, ray, say))
    with writer, closing(episodes):
        for path in paths:
            try:
                features, make = next(episodes)
                writer.check_features(features, writer.features, str(path), writer.root)
                videos = {key: writer.video_file(key) for key in video_keys(features)}
                episode, info = make({key: video.path for key, video in videos.items()})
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

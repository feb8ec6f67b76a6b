"""``t2r export lerobot DEMOS... --ray auto|local|HOST:PORT``: every demonstration's episode made by one Ray task
(1 CPU): read, retargeted, simulated, rendered and its frames encoded in the worker (`produce.make_episode`, the
function the in-process path calls), sent back as the episode's columns and the encoded video bytes. The driver
alone writes the dataset, in the order the demonstrations were given, so the dataset is the in-process one.

    for produced in episodes_on_ray(paths, spec, options, address="auto"):   # in input order
        produced.episode.columns, produced.videos                             # {key: MP4 bytes}

A worker that dies is run again by Ray (``max_retries``: an episode keeps no state); an error of the export itself
(a `T2RError`: an unreadable file, a retargeter without base targets) is raised when its demonstration's turn
comes, after the episodes before it were written, as in process. The demonstration files are read by the workers:
on a cluster they must be on a filesystem every node sees at the same path (docs/scale.md); only the driver
writes the dataset, so ``--out`` may be a local folder.
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from t2r_toolkit.cluster import absolute_retargeter, connect, task_error
from t2r_toolkit.errors import T2RError
from t2r_toolkit.export.episode import RobotEpisode
from t2r_toolkit.export.produce import make_episode, plan_demo
from t2r_toolkit.hands.spec import HandSpec

if TYPE_CHECKING:
    from t2r_toolkit.export.lerobot import ExportOptions

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ProducedEpisode:
    """One demonstration's episode, made in a worker."""

    features: dict
    episode: RobotEpisode
    videos: dict[str, bytes]
    """Video feature key -> the encoded MP4 file of this episode's frames."""
    info: dict
    """``{"stats": {key: image stats}, "video": {key: encoding}}`` (`produce.make_episode`)."""


def _task(path: Path, spec: HandSpec, options: ExportOptions) -> ProducedEpisode:
    """One demonstration, in the worker: its videos encoded into a temporary folder, returned as bytes."""
    item = plan_demo(path, spec, options)
    with tempfile.TemporaryDirectory(prefix="t2r-export-") as tmp:
        files = {key: Path(tmp) / f"{i}.mp4" for i, key in enumerate(item.video_keys)}
        episode, info = make_episode(item, spec, options, files)
        videos = {key: file.read_bytes() for key, file in files.items()}
    return ProducedEpisode(item.features, episode, videos, info)


def episodes_on_ray(paths: Sequence[Path], spec: HandSpec, options: ExportOptions, *, address: str = "auto",
                    max_retries: int = 2, say: Callable[[str], None] = logger.info) -> Iterator[ProducedEpisode]:
    """Every file of ``paths`` submitted at once as a Ray task; their episodes yielded in the order of ``paths``
    (each as soon as it and those before it are done). ``say`` gets a line per demonstration as it finishes. An
    error is raised at its demonstration's turn; closing the iterator cancels the tasks not yet done."""
    import ray

    connect(address)
    options = options.model_copy(update={"retargeter": absolute_retargeter(options.retargeter)})
    remote = ray.remote(_task).options(num_cpus=1, max_retries=max_retries, retry_exceptions=False)
    refs = [remote.remote(Path(p).resolve(), spec, options) for p in paths]
    index = {ref: i for i, ref in enumerate(refs)}
    done: dict[int, object] = {}
    pending = list(refs)
    try:
        for i in range(len(refs)):
            while i not in done:
                ready, pending = ray.wait(pending, num_returns=1)
                k = index[ready[0]]
                try:
                    done[k] = ray.get(ready[0])
                    say(f"[{len(done)}/{len(refs)}] {Path(paths[k]).name}: {done[k].episode.frames} frames")
                except Exception as exc:  # noqa: BLE001 - the export's error, or a worker that died every try
                    done[k] = getattr(exc, "cause", None) or exc
                    say(f"[{len(done)}/{len(refs)}] {Path(paths[k]).name}: failed")
            result = done.pop(i)
            if isinstance(result, T2RError):
                raise result
            if isinstance(result, BaseException):
                raise task_error(result, Path(paths[i]).name) from None
            yield result
    finally:
        for ref in pending:  # an error, Ctrl-C or a closed iterator: the rest is not wanted
            ray.cancel(ref, force=True)

"""``synthetic:TASK?object=...&style=...&seed=...``: the simulated demonstrator as a live sensor source.

On open, the driver synthesizes one demonstration (`synthesize`, a second or two of CPU for ~8 s of
demonstration) and then streams it in real time through `ReplayDriver`'s pacing: HandMotionFrame,
TaxelFrame and ObjectPoseFrame interleaved in time order, exactly as the three real drivers would deliver them,
with ``t_host`` restamped to the moment each frame is handed out (the recorded device times are kept). The live
loop and ``t2r sensors record`` then have a person to watch without any hardware.

Options (URI query or keyword arguments): ``object``, ``style``, ``seed`` (0), ``speed`` (the demonstrator's
``slow``/``normal``/``fast``), ``side`` (``right``), ``person`` (the hand's seed; default the seed),
``config`` (a synth TOML file), ``playback`` (1.0: the real-time factor), ``realtime`` (true),
``restamp`` (true), ``loop`` (false: when true, the same person demonstrates again in the same scene each time
a demonstration ends, the device clocks starting afresh),
``keep`` (a folder to keep the synthesized files in; default a temporary folder removed on close).
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from typing import Any

from t2r_toolkit.errors import T2RError
from t2r_toolkit.sensors.base import SensorError, truthy
from t2r_toolkit.sensors.replay import ReplayDriver
from t2r_toolkit.synth.config import SynthConfig, load_synth_config
from t2r_toolkit.synth.runner import demo_filename, resolve, synthesize
from t2r_toolkit.types import Frame

log = logging.getLogger(__name__)


class SyntheticDriver(ReplayDriver):
    """``synthetic:TASK``: a synthesized demonstration of TASK, streamed in real time."""

    scheme = "synthetic"
    kind = "demo"
    emulator = None

    def __init__(self, target: str, **options: Any):
        own = {k: options.pop(k) for k in ("object", "style", "seed", "speed", "side", "person", "config", "loop",
                                            "keep") if k in options}
        playback = options.pop("playback", 1.0)
        options.setdefault("restamp", True)
        super().__init__(target, speed=playback, **options)
        self.options.update(own)
        if not target:
            raise SensorError("synthetic: name the task to demonstrate, e.g. synthetic:pick?style=pinch")
        self.task = target
        self.object = own.get("object")
        self.style = own.get("style")
        self.seed = int(own.get("seed", 0))
        self.speed_name = str(own.get("speed", "normal"))
        self.side = str(own.get("side", "right"))
        self.person = None if own.get("person") is None else int(own["person"])
        self.loop = truthy(own.get("loop", False))
        self.config = load_synth_config(own["config"]) if own.get("config") else SynthConfig()
        self.keep = None if own.get("keep") is None else Path(str(own["keep"]))
        self._tmp: tempfile.TemporaryDirectory | None = None
        self.results = []
        """The `SynthResult` of every demonstration streamed so far."""

    @property
    def uri(self) -> str:
        return f"{self.scheme}:{self.task}"

    def _synthesize(self, variant: int) -> Path:
        folder = self.keep
        if folder is None:
            if self._tmp is None:
                self._tmp = tempfile.TemporaryDirectory(prefix="t2r-synthetic-")
            folder = Path(self._tmp.name)
        folder.mkdir(parents=True, exist_ok=True)
        try:
            _, object_name, style, _ = resolve(self.task, self.object, self.style, self.speed_name, self.config)
            name = demo_filename(self.task, object_name, style, self.seed)
            if variant:
                name = name.replace(".mcap", f"_{variant}.mcap")
            result = synthesize(self.task, object=object_name, style=style, seed=self.seed, variant=variant,
                                speed=self.speed_name, side=self.side, person=self.person, config=self.config,
                                path=folder / name)
        except T2RError as exc:
            raise SensorError(f"{self.uri}: {exc}") from None
        self.results.append(result)
        log.info("%s: synthesized %s (%.1f s, %.0f %% complete)", self.uri, result.path.name, result.duration_s,
                 100 * result.completion)
        return result.path

    def _load(self, path: Path) -> None:
        """Point the replay machinery at ``path`` and load its frames (the URI stays ``synthetic:TASK``)."""
        task = self.target
        self.target = str(path)
        try:
            super()._open_device()
        finally:
            self.target = task

    def _open_device(self) -> None:
        self._variant = 0
        self._load(self._synthesize(self._variant))

    def _close_device(self) -> None:
        super()._close_device()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def _read(self, timeout: float | None) -> Frame | None:
        try:
            return super()._read(timeout)
        except StopIteration:
            if not self.loop:
                raise
        # the same person demonstrates again in the same scene (the metadata stays true); like a new session of
        # the devices, their clocks start afresh, so the order check starts afresh too
        self._variant += 1
        self._load(self._synthesize(self._variant))
        self.reset_order()
        return super()._read(timeout)

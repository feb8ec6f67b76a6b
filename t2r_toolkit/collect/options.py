"""What `Collector` runs: `CollectOptions` and the loop's constants."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from t2r_toolkit.retarget import DEFAULT as DEFAULT_RETARGETER
from t2r_toolkit.sensors.base import Driver
from t2r_toolkit.types import HandMotionFrame, ObjectPoseFrame, TaxelFrame

DEFAULT_SOURCE = "synthetic:pick"
DEFAULT_RATE_HZ = 60.0
STAGES = ("read", "retarget", "sim", "record", "compute", "compute_cpu", "viewer", "frame_to_view")
"""Latency stages [ms]: compute = read + retarget + sim + record of one tick (wall time), compute_cpu = the CPU
time the tick thread spent on them (what the loop costs, without waiting for a core or the GIL), viewer = one
viewer update, frame_to_view = from the arrival of the hand frame behind the poses a viewer update sends (the
oldest over the hands) to that update's batch leaving for the browser (the page's receive and draw come on top:
`benchmarks/page_latency.py`)."""
KINDS = {HandMotionFrame: "hand", TaxelFrame: "glove", ObjectPoseFrame: "object"}
PERIOD_FRAMES = 10
"""Frames before a stream's period is trusted for staleness ..."""
UNKNOWN_PERIOD_STALE_S = 0.5
"""... until then a stream is stale after this long without a frame [s]."""
PROGRESS_SUMMARY_S = 5.0
"""[s] of episode time between the provisional ``collect_summary`` records written into the open episode file
(the first at its first tick), so that an episode killed outright (SIGKILL, power) keeps its counts."""


@dataclass(frozen=True)
class CollectOptions:
    """What `Collector` runs. Times in seconds, rates in Hz."""

    hands: tuple[str, ...] = ("leap",)
    """Registered hand names or aliases, or hand files (.toml)."""
    allow_outside: bool = False
    """A hand file may read its model (meshes, includes) outside its own folder (``--allow-outside``)."""
    collision: str | None = None
    """The hands' collision geoms, ``model`` or ``capsules`` (``--collision``); None: each hand file's own."""
    sources: tuple[str | Driver, ...] = (DEFAULT_SOURCE,)
    """Driver URIs (or opened-or-not `Driver` objects); ``replay:`` sources are restamped to the live clock."""
    retargeter: str = DEFAULT_RETARGETER
    task: str | None = None
    """The task scene (table, object); default: the one the sources' metadata names."""
    object: str | None = None
    seed: int | None = None
    layout: str | None = None
    """The glove's tactile layout; default: the sources' metadata, else ``juqiao_<side>``."""
    out: Path = Path("demos")
    episodes: int | None = None
    """Stop after this many kept episodes (None: until stopped or the sources end)."""
    duration: float | None = None
    """Each episode stops (and is kept) after this long; None: until stopped."""
    auto_start: bool = True
    """Start an episode at once (and the next one after each --duration); False: wait for `request("start")`."""
    rate_hz: float = DEFAULT_RATE_HZ
    viewer_hz: float = 30.0
    stale_factor: float = 5.0
    """A stream is stale after ``stale_factor`` of its periods without a frame ..."""
    stale_min_s: float = 0.25
    """... and never sooner than this [s]: a busy machine delays a thread by 0.1 s now and then."""
    startup_s: float = 3.0
    """A source that delivered nothing this long after the start is stale."""
    pose_delay_s: float = 0.0
    """Show the object where it was this long ago, interpolated between tracker samples; 0 holds the newest."""
    keep_timings: bool = False
    """Keep every tick's latencies (for benchmarks); otherwise only a window for the percentiles."""
    retarget_budget_s: float | None = None
    """How long a tick waits for the retargeters' result of its frame [s]; None: half the tick period. A frame
    that takes longer (an IK cold start) is used by a later tick."""
    retarget_processes: bool | None = None
    """Each hand's retargeter in a process of its own (`RemoteRetargeter`); None: when there are several hands.
    In one process the hands' IK threads and the tick's simulation share one GIL: with three hands that took the
    tick's compute p95 to 16.5 ms at 6 ms of CPU."""
    robot: str | None = None
    """Mirror the first hand's targets on this real robot (``dynamixel:/dev/ttyUSB0``, `t2r_toolkit.robot.mirror`)."""
    switch_interval_s: float | None = 0.0005
    """Python's thread switch interval while the loop runs (default 5 ms): MuJoCo releases the GIL in every
    physics step, and taking it back from the viewer thread may otherwise cost up to 5 ms per step. None keeps it."""



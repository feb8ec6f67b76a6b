"""The live collection loop behind ``t2r collect``: sources -> retargeter -> simulated hand + tracked object ->
region contacts -> viewer and recording, every tick (paper §III-C, "Closed-loop demonstration collection").

    collector = Collector(CollectOptions(hands=("leap",), sources=("synthetic:pick",), duration=5, episodes=1))
    summaries = collector.run()          # blocks until --episodes are kept, the sources end or stop() is called

Threads, so that nothing slow stalls the tick:

- one per source: ``driver.read`` into a latest-value slot per stream (hand motion, glove, object pose) and, while
  an episode records, into the recorder's queue (every frame, not only the newest);
- the tick (the caller of `Collector.run`), at a fixed rate (60 Hz by default): take the newest frames, retarget
  each hand, step each hand's `Reconstructor` (tracked mode) with the object pose held at the tick time, publish a
  `LiveState` snapshot and queue the tick's records;
- one per hand: its retargeter (`RetargetWorker`); the tick waits at most half a period for a frame's target, so
  an IK cold start (40-80 ms) is used a few ticks later instead of stalling them;
- the recorder: writes the queue into the episode's MCAP (`DemoWriter`), so a slow disk delays only the file;
- the viewer (`t2r_toolkit.collect.view`), at its own rate from the newest snapshot: a slow browser gets fewer
  frames, the tick never waits for it.

Per tick the episode file gets ``/collect/tick`` ``[index, t, dt]`` (t, dt [s]), ``/collect/object_pose`` (7,) (the
pose the simulations held), ``/human/contacts`` (9,) bool (the live binarised touch, T1..P4) and per hand
``/robot/<hand>/targets`` ``[q (dof), q_base (6)]``, ``/robot/<hand>/contacts`` (K,) bool and
``/robot/<hand>/forces`` (K,) [N]. Every hand's simulation is reset onto the episode's first tick targets, so an
offline `Reconstructor` fed the recorded targets, poses and dt reproduces the recorded contacts exactly.

Modules: `options` (`CollectOptions`, constants), `sources` (`Source`, `LiveTouch`), `hands` (`RetargetWorker`,
`HandSim`), `recorder` (`Recorder`), `episodes` (`EpisodeSummary`), `loop` (`Collector`), `control` (its episodes), `state`
(`Timings`, `LiveState`); the viewer
is `t2r_toolkit.collect.view`.
"""

from typing import TYPE_CHECKING

from t2r_toolkit.lazy import lazy_exports

if TYPE_CHECKING:
    from t2r_toolkit.collect.episodes import EpisodeSummary
    from t2r_toolkit.collect.hands import HandSim, RetargetWorker
    from t2r_toolkit.collect.loop import Collector
    from t2r_toolkit.collect.options import DEFAULT_RATE_HZ, DEFAULT_SOURCE, STAGES, CollectOptions
    from t2r_toolkit.collect.recorder import Recorder
    from t2r_toolkit.collect.sources import LiveTouch, Source, StreamState
    from t2r_toolkit.collect.state import HandView, LiveState, Timings

# the loop (MuJoCo, the retargeters) loads on first use: `t2r --help` reads only `options`' defaults
__getattr__, __dir__ = lazy_exports(__name__, {
    "episodes": ("EpisodeSummary",),
    "hands": ("HandSim", "RetargetWorker"),
    "loop": ("Collector",),
    "options": ("DEFAULT_RATE_HZ", "DEFAULT_SOURCE", "STAGES", "CollectOptions"),
    "recorder": ("Recorder",),
    "sources": ("LiveTouch", "Source", "StreamState"),
    "state": ("HandView", "LiveState", "Timings"),
})

__all__ = ["DEFAULT_RATE_HZ", "DEFAULT_SOURCE", "STAGES", "CollectOptions", "Collector", "EpisodeSummary", "HandSim",
           "HandView", "LiveState", "LiveTouch", "Recorder", "RetargetWorker", "Source", "StreamState", "Timings"]

"""The tick loop: `Collector` (sources -> hands -> recorder, viewer snapshots); its episodes are `control`, what it
measures and publishes `state`."""

from __future__ import annotations

import gc
import logging
import math
import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.collect.control import EpisodeControl
from t2r_toolkit.collect.episodes import Episode, EpisodeSummary
from t2r_toolkit.collect.hands import HandSim
from t2r_toolkit.collect.options import (
    PERIOD_FRAMES,
    UNKNOWN_PERIOD_STALE_S,
    CollectOptions,
)
from t2r_toolkit.collect.recorder import Recorder, check_folder
from t2r_toolkit.collect.sources import LiveTouch, Source, pose_at
from t2r_toolkit.collect.state import HandView, LiveState, Timings
from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import find_hand
from t2r_toolkit.retarget.registry import build_retargeter, retargeter_needs
from t2r_toolkit.retarget.remote import RemoteRetargeter
from t2r_toolkit.sensors.base import Driver, open_driver, parse_uri, split_query
from t2r_toolkit.sim.objects import task_object_geometry
from t2r_toolkit.types import Frame

log = logging.getLogger(__name__)




class Collector(EpisodeControl):
    """The runner of the live loop; see the module docstring. One thread calls `run`; others may call
    `request` (start, stop, keep, discard), `stop`, `status` and `snapshot`.

    ``viewer_factory(collector)`` makes the viewer (an object with ``start()`` and ``stop()``), e.g.
    `t2r_toolkit.collect_view.CollectView.factory`; None runs headless."""

    def __init__(self, options: CollectOptions, *, viewer_factory: Callable[[Collector], Any] | None = None):
        if not options.rate_hz > 0:
            raise T2RError(f"--rate must be positive, got {options.rate_hz}")
        if not options.hands:
            raise T2RError("give at least one --hand")
        if not options.sources:
            raise T2RError("give at least one --source")
        self.options = opt = options
        self.period = 1.0 / opt.rate_hz
        self.retarget_budget = 0.5 * self.period if opt.retarget_budget_s is None else opt.retarget_budget_s
        specs = [find_hand(name, allow_outside=opt.allow_outside, collision=opt.collision) for name in opt.hands]
        sides = {s.side for s in specs}
        if len(sides) > 1:
            raise T2RError(f"the hands {', '.join(s.name for s in specs)} are of different sides; one person "
                           "drives them all, so give hands of one side")
        self.side = sides.pop()
        needs = retargeter_needs(opt.retargeter)
        if needs.future:  # refused before any source opens
            build_retargeter(opt.retargeter, specs[0], live=True)
        check_folder(opt.out)  # before any device is opened: a folder that cannot be written is one line
        self.recorder = Recorder()
        self.sources: list[Source] = []
        try:
            for item in opt.sources:
                self.sources.append(self._open(item))
            self.scene = self._scene()
            geometry = task_object_geometry(self.scene["build"], self.scene["object"]) if needs.object_geometry \
                else None
            processes = opt.retarget_processes if opt.retarget_processes is not None else len(specs) > 1
            if processes:  # started together, then waited for: each imports the toolkit and builds its IK
                retargeters = [RemoteRetargeter(opt.retargeter, name, geometry=geometry, allow_outside=opt.allow_outside,
                                                collision=opt.collision) for name in opt.hands]
                try:
                    for r in retargeters:
                        r.wait_ready(60.0)
                except BaseException:
                    for r in retargeters:
                        r.close()
                    raise
            else:
                retargeters = [build_retargeter(opt.retargeter, spec, geometry=geometry, live=True) for spec in specs]
            self.hands = [HandSim(label, spec, r, self.scene["build"])
                          for label, spec, r in zip(_labels([s.name for s in specs]), specs, retargeters)]
            self.touch = self._touch()
            self.mirror = None
            if opt.robot is not None:  # the real hand follows the first hand's targets
                from t2r_toolkit.robot.mirror import RobotMirror

                self.mirror = RobotMirror(opt.robot, specs[0])
        except BaseException:
            for s in self.sources:
                s.driver.close()
            for h in getattr(self, "hands", ()):
                h.close()
            raise
        self.instance = self.hands[0].rec.instance
        self.timings = Timings(keep=opt.keep_timings)
        self.summaries: list[EpisodeSummary] = []
        self.on_summary: Callable[[EpisodeSummary], None] | None = None
        self.tick_count = 0
        self.late_ticks = 0
        """Ticks skipped because the loop was late by whole periods ..."""
        self.late_ticks_compute = 0
        """... of which a tick that computed past its period explains this many (the rest: the tick thread woke
        late, another process or the machine having the core)."""
        self.first_tick = self.last_tick = math.nan
        """`time.monotonic` of the first and the latest tick."""
        self.tick_times: deque = deque(maxlen=int(2 * opt.rate_hz) + 2)
        self.stop_reason: str | None = None
        self._stop = threading.Event()
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._episode: Episode | None = None
        self._pending: Episode | None = None
        """A stopped episode waiting for keep or discard."""
        self._closing: deque[Episode] = deque()
        """Decided episodes whose files the recorder is still closing (reported, in order, once it has)."""
        self._last_hand: tuple[int, int] = (-1, 0)
        self._last_glove: tuple[int, int] = (-1, 0)
        self._human9: np.ndarray | None = None
        self._other_side = 0
        self._state: LiveState | None = None
        self._ticked = threading.Condition()
        self._started = math.nan
        self._viewer = viewer_factory(self) if viewer_factory is not None else None

    # -- setup ------------------------------------------------------------------------------------------
    def _open(self, item: str | Driver) -> Source:
        if isinstance(item, Driver):
            driver, uri = item, item.uri
        else:
            scheme, target = parse_uri(item)
            target, query = split_query(target)
            if scheme == "replay":
                query.setdefault("restamp", True)  # the recording's clock is long past: live fusion uses now
            driver, uri = open_driver(f"{scheme}:{target}", **query), item
        driver.open()
        return Source(driver, uri, self.recorder.frame)

    def _meta(self, key: str) -> Any:
        """``key`` from the first source whose metadata has it (a replayed demo, the synthetic demonstrator)."""
        for s in self.sources:
            if s.metadata.get(key) is not None:
                return s.metadata[key]
        return None

    def _scene(self) -> dict:
        from t2r_toolkit.tasks.base import get_task

        opt = self.options
        source_task = self._meta("task")
        name = opt.task or source_task
        if name is None:
            raise T2RError("no task scene: the sources name none; pass --task (the object's scene, e.g. pick)")
        task = get_task(str(name))
        same = source_task is None or str(source_task) == task.name  # the sources' object and seed apply
        obj = opt.object if opt.object is not None else self._meta("object") if same else None
        if opt.seed is not None:
            seed = opt.seed
        else:
            seed = int(self._meta("seed") or 0) if same else 0
        randomize = bool(self._meta("randomize")) if same and self._meta("randomize") is not None else True
        return {"task": task.name, "object": obj, "seed": seed, "randomize": randomize, "source": self._scene_keys(),
                "build": lambda scene: task.build(scene, object=obj, seed=seed, randomize=randomize)}

    def _scene_keys(self) -> tuple:
        return tuple(self._meta(k) for k in ("task", "object", "seed", "randomize"))

    def _touch(self) -> LiveTouch:
        from t2r_toolkit.plugins import get_plugins
        from t2r_toolkit.sensors.layout import load_layout
        from t2r_toolkit.sensors.touch import demo_thresholds

        name = str(self.options.layout or self._meta("layout") or f"juqiao_{self.side}")
        if name.endswith(".toml") and Path(name).is_file():
            layout = load_layout(name)
        else:
            layout = get_plugins()["tactile_layouts"].get(name)
        value = self._meta("tactile_thresholds") if self.options.layout is None else None
        thresholds = None
        if isinstance(value, dict):
            thresholds = demo_thresholds(layout, np.zeros((0, layout.num_slots)), value)[0]
        return LiveTouch(layout, thresholds)

    # -- control ----------------------------------------------------------------------------------------
    def request(self, command: str) -> None:
        """``start``, ``stop``, ``keep`` or ``discard``, carried out at the next tick (any thread)."""
        if command not in ("start", "stop", "keep", "discard"):
            raise T2RError(f"unknown episode command {command!r}; expected start, stop, keep or discard")
        self._requests.put(command)

    def stop(self, reason: str = "stopped") -> None:
        """End the loop after the current tick (safe from a signal handler); the open episode is kept."""
        if self.stop_reason is None:
            self.stop_reason = reason
        self._stop.set()

    def abort(self) -> None:
        """Close the open episode file now (a second Ctrl-C); records still queued are lost."""
        self.recorder.abort()

    @property
    def episode_state(self) -> str:
        if self._episode is not None:
            return f"recording {self._episode.index}" if self._episode.live else f"waiting {self._episode.index}"
        if self._pending is not None:
            return f"stopped {self._pending.index}"
        return "idle"

    def snapshot(self) -> LiveState | None:
        """The newest tick's state (None before the first tick)."""
        return self._state

    def wait_tick(self, timeout: float) -> LiveState | None:
        """Block until the next tick has published (or ``timeout`` [s]); the newest state. The viewer draws right
        after a tick, in the loop's idle time, so that its Python work rarely competes with a tick for the GIL."""
        with self._ticked:
            self._ticked.wait(timeout)
        return self._state

    # -- the loop ---------------------------------------------------------------------------------------
    def run(self) -> list[EpisodeSummary]:
        """Tick until stopped, --episodes kept or every source ended; returns the episode summaries."""
        opt = self.options
        for s in self.sources:
            s.start()
        self._started = start = time.monotonic()
        if self._viewer is not None:
            self._viewer.start()
        if opt.auto_start:
            self.request("start")
        k, last_k, ended = 0, -1, start
        interval = sys.getswitchinterval()
        if opt.switch_interval_s is not None:
            sys.setswitchinterval(opt.switch_interval_s)
        # the setup's objects (models, modules, the synthetic demonstration) never become garbage: leave them out
        # of every collection, which would otherwise walk them all in a 10-30 ms pause now and then
        gc.collect()
        gc.freeze()
        try:
            if self.mirror is not None:  # last, so that its watchdog sees the first tick's command in time
                self.mirror.start()
                start = ended = time.monotonic()
            while not self._stop.is_set():
                now = time.monotonic()
                wait = start + k * self.period - now
                if wait > 0:
                    time.sleep(min(wait, 0.05))  # a plain sleep: a signal handler runs at once
                    continue
                behind = int(-wait / self.period)
                if behind:  # late by whole periods: skip the ticks missed, keep the schedule
                    self.late_ticks += behind
                    # those the last tick's own overrun explains; the rest the thread woke late for (another
                    # process, or the machine, had the core)
                    overrun = ended - (start + k * self.period)  # a skipped tick's whole slot went to the last one
                    self.late_ticks_compute += min(behind, max(0, int(overrun / self.period)))
                    k += behind
                self._tick(now, (k - last_k) * self.period if last_k >= 0 else self.period)
                ended = time.monotonic()
                last_k, k = k, k + 1
                if all(s.ended for s in self.sources):
                    self.stop("sources ended")
                elif self.recorder.error is not None:  # the disk is full, the folder went read-only, ...
                    self.stop("recording failed")
                self._report()
        finally:
            sys.setswitchinterval(interval)
            gc.unfreeze()
            self._finish()
        return self.summaries

    def _finish(self) -> None:
        reason = self.stop_reason or "stopped"
        if self._episode is not None:
            self._end_episode(reason, keep=True)
        if self._pending is not None:
            self._decide(True)  # an undecided episode is kept: its file is already whole
        for s in self.sources:
            s.request_stop()
        for h in self.hands:
            h.close()
        if self.mirror is not None:
            self.mirror.close()
        if self._viewer is not None:
            self._viewer.stop()
        for s in self.sources:
            s.stop()
        if not self.recorder.finish():
            log.warning("the recorder did not finish writing within 30 s")
        self._report(final=True)

    def _tick(self, now: float, dt: float) -> None:
        t0, cpu0 = time.perf_counter(), time.thread_time()
        wall = time.time()
        self.tick_times.append(now)
        self._commands(now)
        # read: the newest frame of every stream, the object pose at the tick time, the human's touch
        self._check_stale(now)
        hand_frame, key = self._newest("hand")
        pose = self._object_pose(now)
        glove, glove_key = self._newest("glove")
        if glove is not None and glove_key != self._last_glove:  # binarise (and calibrate on) each frame once
            self._last_glove, self._human9 = glove_key, self.touch.update(glove.taxels)
        human9 = self._human9
        t1 = time.perf_counter()
        # retarget: only a new hand frame (retargeting one frame twice would only filter it again), every hand on
        # its own worker; a result not ready within the budget (a cold start) is taken in a later tick
        if hand_frame is not None and key != self._last_hand:
            self._last_hand = key
            if hand_frame.side == self.side:
                for h in self.hands:
                    h.submit(hand_frame, pose, human9)
            elif not self._other_side:
                log.warning("hand motion of the %s hand ignored: the hands are %s hands", hand_frame.side, self.side)
                self._other_side += 1
        deadline = t1 + self.retarget_budget
        for h in self.hands:
            h.take(deadline)
        if self.mirror is not None:
            self.mirror.update(self.hands[0].target)
        t2 = time.perf_counter()
        # sim: a new episode resets every hand onto this tick's targets, so that the file replays exactly
        ep = self._episode
        if ep is not None and not ep.live and all(h.target is not None for h in self.hands):
            for h in self.hands:
                h.reset(pose)
            ep.live = True
        for h in self.hands:
            if h.target is None:
                continue
            if h.state is None:
                h.reset(pose)  # its first target: start there, not at the model's origin
            h.step(dt, pose)
        t3 = time.perf_counter()
        if ep is not None and ep.live:
            self._record(ep, wall, dt, pose, human9, now)
        t4, cpu4 = time.perf_counter(), time.thread_time()
        self.tick_count += 1
        self.first_tick = now if self.tick_count == 1 else self.first_tick
        self.last_tick = now
        self._publish(hand_frame, human9, pose)
        for stage, seconds in (("read", t1 - t0), ("retarget", t2 - t1), ("sim", t3 - t2), ("record", t4 - t3),
                               ("compute", t4 - t0), ("compute_cpu", cpu4 - cpu0)):
            self.timings.add(stage, 1e3 * seconds)
        if ep is not None and self.options.duration is not None and now - ep.started >= self.options.duration:
            self._end_episode("duration", keep=True)
            if self.options.auto_start and not self._stop.is_set():
                self._start_episode(now)

    def _newest(self, kind: str) -> tuple[Frame | None, tuple[int, int]]:
        """The newest frame of ``kind`` from the first source (in --source order) whose stream is not stale, else
        from the first that has one; with a key ``(source index, sequence)`` that changes with every frame."""
        fallback: tuple[Frame | None, tuple[int, int]] = (None, (-1, 0))
        for i, s in enumerate(self.sources):
            frame, seq, _ = s.latest(kind)
            if frame is None:
                continue
            if not s.streams[kind].stale:
                return frame, (i, seq)
            if fallback[0] is None:
                fallback = (frame, (i, seq))
        return fallback

    def _object_pose(self, now: float) -> np.ndarray:
        """(7,) the tracked object pose at ``now``: from the first live tracker, else the last pose any gave."""
        held = None
        for s in self.sources:
            with s.lock:
                samples = list(s.poses)
                stream = s.streams.get("object")
            if samples and stream is not None and not stream.stale:
                return pose_at(samples, now - self.options.pose_delay_s)
            if samples and held is None:
                held = samples[-1][1].copy()
        return held if held is not None else np.asarray(self.instance.object.pose_world, float)

    def _check_stale(self, now: float) -> None:
        opt = self.options
        for s in self.sources:
            with s.lock:
                streams = list(s.streams.values())
            if not streams and not s.silent and now - self._started > opt.startup_s:
                s.silent = True
                log.warning("%s: no frame in %.1f s since the start: stale", s.uri, now - self._started)
            for st in streams:
                if s.ended:  # an ended source is shown as ended, not counted as stale
                    st.stale = True
                    continue
                period = st.period if math.isfinite(st.period) else self.period
                limit = max(opt.stale_min_s, opt.stale_factor * period)
                if st.frames < PERIOD_FRAMES:  # the period is not known yet
                    limit = max(limit, UNKNOWN_PERIOD_STALE_S)
                stale = now - st.arrival > limit
                if stale and not st.stale:
                    st.stale_events += 1
                    st.stale_since = st.arrival
                    log.warning("%s: no %s frame for %.2f s (period %.0f ms): stale", s.uri, st.name,
                                now - st.arrival, 1e3 * period)
                elif st.stale and not stale:
                    log.info("%s: %s frames again after %.2f s", s.uri, st.name, now - st.stale_since)
                st.stale = stale

    def _publish(self, hand_frame, human9, pose) -> None:
        views = []
        for h in self.hands:
            if h.state is None:
                continue
            d = h.rec.data
            human = None if human9 is None else human9[h.human_index]
            views.append(HandView(h.label, d.xpos.copy(), d.xquat.copy(), h.state.contact, human, h.state.forces,
                                  h.target_t_host))
        self._state = LiveState(self.tick_count, tuple(views), hand_frame, human9, pose, self.episode_state,
                                time.time())
        with self._ticked:
            self._ticked.notify_all()

    # -- episodes ---------------------------------------------------------------------------------------
    def _done(self) -> bool:
        n = self.options.episodes
        kept = sum(1 for s in self.summaries if s.kept) + sum(1 for ep in self._closing if ep.keep)
        return n is not None and kept >= n

    def status(self) -> dict:
        """Loop rate [Hz], per-stage (p50, p95) [ms], dropped frames, late ticks, streams and the episode."""
        times = list(self.tick_times)
        rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 2 and times[-1] > times[0] else math.nan
        now = time.monotonic()
        streams = []
        for s in self.sources:
            with s.lock:
                items = list(s.streams.items())
            for k, st in items:
                streams.append({"name": f"{s.uri}/{k}", "rate_hz": 1.0 / st.period if st.period > 0 else math.nan,
                                "age_s": now - st.arrival, "stale": st.stale, "stale_events": st.stale_events,
                                "ended": s.ended})
            if not items:
                streams.append({"name": s.uri, "rate_hz": math.nan, "age_s": math.inf, "stale": s.silent,
                                "stale_events": int(s.silent), "ended": s.ended})
        ep = self._episode
        return {"rate_hz": rate, "target_hz": self.options.rate_hz, "ticks": self.tick_count,
                "latency_ms": self.timings.percentiles(), "dropped": self._dropped(), "late_ticks": self.late_ticks,
                "late_ticks_compute": self.late_ticks_compute,
                "streams": streams, "episode": self.episode_state,
                "episode_s": None if ep is None else now - ep.started, "touch": self.touch.source,
                "kept": sum(1 for s in self.summaries if s.kept), "recorder_backlog": self.recorder.backlog_max,
                "retarget_errors": {h.label: sum(h.errors.values()) for h in self.hands}}


def _labels(names: Sequence[str]) -> list[str]:
    """Unique topic labels: a hand given twice becomes ``name``, ``name_2``, ..."""
    out, seen = [], {}
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}_{seen[n]}")
    return out

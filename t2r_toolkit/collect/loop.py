"""The tick loop: `Collector` (sources -> hands -> recorder, viewer snapshots), its `Timings` and `LiveState`."""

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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.collect.episodes import Episode, EpisodeSummary
from t2r_toolkit.collect.hands import HandSim
from t2r_toolkit.collect.options import (
    PERIOD_FRAMES,
    PROGRESS_SUMMARY_S,
    STAGES,
    UNKNOWN_PERIOD_STALE_S,
    CollectOptions,
)
from t2r_toolkit.collect.recorder import Recorder, check_folder
from t2r_toolkit.collect.sources import LiveTouch, Source, pose_at
from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HUMAN_REGIONS
from t2r_toolkit.retarget.registry import build_retargeter, retargeter_needs
from t2r_toolkit.retarget.remote import RemoteRetargeter
from t2r_toolkit.sensors.base import Driver, open_driver, parse_uri, split_query
from t2r_toolkit.sim.objects import task_object_geometry
from t2r_toolkit.types import Frame, HandMotionFrame

log = logging.getLogger(__name__)


# -- latency ----------------------------------------------------------------------------------------------
class Timings:
    """Per-stage durations [ms] in a sliding window (and all of them with ``keep``)."""

    def __init__(self, window: int = 600, keep: bool = False):
        self._window = {s: deque(maxlen=window) for s in STAGES}
        self.all: dict[str, list[float]] | None = {s: [] for s in STAGES} if keep else None

    def add(self, stage: str, ms: float) -> None:
        self._window[stage].append(ms)
        if self.all is not None:
            self.all[stage].append(ms)

    def percentiles(self) -> dict[str, tuple[float, float]]:
        """stage -> (p50, p95) [ms] over the window (NaN when empty)."""
        out = {}
        for s, values in self._window.items():
            v = np.fromiter(list(values), float)
            out[s] = (float(np.percentile(v, 50)), float(np.percentile(v, 95))) if len(v) else (math.nan, math.nan)
        return out


# -- the live state the viewer shows ----------------------------------------------------------------------
@dataclass(frozen=True)
class HandView:
    label: str
    xpos: np.ndarray
    """(nbody, 3) body positions of the hand's simulation [m]."""
    xquat: np.ndarray
    contact: np.ndarray
    """(K,) bool"""
    human: np.ndarray | None
    """(K,) bool: the human's touch on the paired regions."""
    forces: np.ndarray


@dataclass(frozen=True)
class LiveState:
    """A snapshot published by every tick (the viewer reads the newest)."""

    tick: int
    hands: tuple[HandView, ...]
    hand_frame: HandMotionFrame | None
    human_touch: np.ndarray | None
    """(9,) bool T1..P4"""
    object_pose: np.ndarray | None
    episode: str
    """idle | recording N | stopped N (keep or discard?)"""


class Collector:
    """The runner of the live loop; see the module docstring. One thread calls `run`; others may call
    `request` (start, stop, keep, discard), `stop`, `status` and `snapshot`.

    ``viewer_factory(collector)`` makes the viewer (an object with ``start()`` and ``stop()``), e.g.
    `t2r_toolkit.collect_view.CollectView.factory`; None runs headless."""

    def __init__(self, options: CollectOptions, *, viewer_factory: Callable[[Collector], Any] | None = None):
        from t2r_toolkit.plugins import get_plugins

        if not options.rate_hz > 0:
            raise T2RError(f"--rate must be positive, got {options.rate_hz}")
        if not options.hands:
            raise T2RError("give at least one --hand")
        if not options.sources:
            raise T2RError("give at least one --source")
        self.options = opt = options
        self.period = 1.0 / opt.rate_hz
        self.retarget_budget = 0.5 * self.period if opt.retarget_budget_s is None else opt.retarget_budget_s
        plugins = get_plugins()
        specs = [plugins.hands.get(name) for name in opt.hands]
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
                retargeters = [RemoteRetargeter(opt.retargeter, name, geometry=geometry) for name in opt.hands]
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
            views.append(HandView(h.label, d.xpos.copy(), d.xquat.copy(), h.state.contact, human, h.state.forces))
        self._state = LiveState(self.tick_count, tuple(views), hand_frame, human9, pose, self.episode_state)
        with self._ticked:
            self._ticked.notify_all()

    # -- episodes ---------------------------------------------------------------------------------------
    def _done(self) -> bool:
        n = self.options.episodes
        kept = sum(1 for s in self.summaries if s.kept) + sum(1 for ep in self._closing if ep.keep)
        return n is not None and kept >= n

    def _commands(self, now: float) -> None:
        while True:
            try:
                cmd = self._requests.get_nowait()
            except queue.Empty:
                return
            if cmd == "start":
                if self._pending is not None:
                    self._decide(True)  # starting the next episode keeps an undecided one
                if self._episode is None and not self._stop.is_set():
                    self._start_episode(now)
            elif cmd == "stop" and self._episode is not None:
                self._end_episode("stop button", keep=None)
            elif cmd in ("keep", "discard"):
                if self._episode is not None:
                    self._end_episode(f"{cmd} button", keep=None)
                if self._pending is not None:
                    self._decide(cmd == "keep")

    def _next_path(self) -> tuple[int, Path]:
        """The next free ``episode_NNN.mcap`` in --out (never overwrites an earlier session's file)."""
        taken = [int(p.stem[len("episode_"):]) for p in self.options.out.glob("episode_*.mcap")
                 if p.stem[len("episode_"):].isdigit()]
        used = ([s.index for s in self.summaries] + [ep.index for ep in self._closing]
                + ([self._pending.index] if self._pending else []))
        index = max(taken + used, default=0) + 1
        return index, self.options.out / f"episode_{index:03d}.mcap"

    def _start_episode(self, now: float) -> None:
        if self._scene_keys() != self.scene["source"]:  # e.g. synthetic:...?loop=true moved on to a new seed
            log.warning("the sources now demonstrate another scene (task, object, seed, randomize %s, was %s); the "
                        "hands are still simulated in the first one: restart collect for the new scene",
                        self._scene_keys(), self.scene["source"])
        index, path = self._next_path()
        stale0 = {f"{s.uri}/{k}": st.stale_events for s in self.sources for k, st in list(s.streams.items())}
        self._episode = ep = Episode(index, path, now, stale0, self.late_ticks, self._dropped())
        meta = self._metadata()
        ep.thresholds_written = "tactile_thresholds" in meta
        ep.result = self.recorder.open(path, meta)
        log.info("episode %d: recording to %s", index, path)

    def _metadata(self) -> dict:
        sc = self.scene
        hands = {h.label: {"hand": h.spec.name, "joints": list(h.spec.joints), "regions": list(h.regions),
                           "targets": f"q ({h.spec.dof}) then q_base (6)"} for h in self.hands}
        meta = {"task": sc["task"], "object": sc["object"] or self.instance.object.name, "seed": sc["seed"],
                "randomize": sc["randomize"], "hand": self.hands[0].spec.name, "layout": self.touch.layout.name,
                "sources": [s.uri for s in self.sources], "recorded_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "collect": {"rate_hz": self.options.rate_hz, "retargeter": self.options.retargeter,
                            "mode": "tracked", "hands": hands}}
        th = self.touch.metadata()
        if th is not None:
            meta["tactile_thresholds"] = th
        return meta

    def _record(self, ep: Episode, wall: float, dt: float, pose: np.ndarray, human9, now: float) -> None:
        rec = self.recorder
        ep.touched += human9 is not None
        human9 = np.zeros(len(HUMAN_REGIONS), bool) if human9 is None else human9
        rec.array("/collect/tick", np.array([ep.ticks, now - ep.started, dt]), wall)
        rec.array("/collect/object_pose", pose, wall)
        rec.array("/human/contacts", human9, wall)
        for h in self.hands:
            rec.array(f"/robot/{h.label}/targets", h.targets_row, wall)
            rec.array(f"/robot/{h.label}/contacts", h.state.contact, wall)
            rec.array(f"/robot/{h.label}/forces", h.state.forces, wall)
            ep.robot.setdefault(h.label, []).append(h.state.contact)
        ep.t.append(now - ep.started)
        ep.human.append(human9)
        ep.ticks += 1
        # what becomes known while recording goes into the file at once, so that a killed episode keeps it
        if not ep.thresholds_written and self.touch.thresholds is not None:  # calibrated live just now
            rec.metadata({"tactile_thresholds": self.touch.metadata()})
            ep.thresholds_written = True
        if now - ep.started >= ep.next_progress:
            ep.next_progress += PROGRESS_SUMMARY_S
            rec.metadata({"collect_summary": {**self._summary(ep, None, now, scored=False).as_dict(), "partial": True},
                          "driver_stats": {s.uri: s.driver.stats.as_dict() for s in self.sources}})

    def _dropped(self) -> int:
        """Frames the drivers could not use (incomplete, corrupt, duplicated, out of order), all sources."""
        total = 0
        for s in self.sources:
            st = s.driver.stats
            total += st.dropped + st.corrupt + st.duplicates + st.out_of_order
        return total

    def _end_episode(self, reason: str, *, keep: bool | None) -> None:
        """Finalise the open episode's file; ``keep`` None leaves keep-or-discard to a later request."""
        ep, self._episode = self._episode, None
        if ep is None:
            return
        summary = self._summary(ep, reason, time.monotonic())
        meta = {"collect_summary": summary.as_dict(), "stopped_by": reason,
                "driver_stats": {s.uri: s.driver.stats.as_dict() for s in self.sources}}
        th = self.touch.metadata()
        if th is not None:
            meta["tactile_thresholds"] = th
        self.recorder.close(meta)
        ep.summary = summary
        self._pending = ep
        log.info("episode %d: %d ticks in %.1f s (%s)", ep.index, ep.ticks, summary.duration_s, reason)
        if keep is not None:
            self._decide(keep)

    def _summary(self, ep: Episode, reason: str | None, now: float, *, scored: bool = True) -> EpisodeSummary:
        """The episode so far; ``scored`` False leaves out the contact agreement (cheap, for the provisional one)."""
        from t2r_toolkit.eval.metrics import evaluate_contacts

        if scored:
            t = np.asarray(ep.t, float)
            human9 = np.asarray(ep.human, bool).reshape(-1, len(HUMAN_REGIONS))
        hands = {}
        for h in self.hands:
            robot = np.asarray(ep.robot.get(h.label, []), bool).reshape(-1, len(h.regions)) if scored else ()
            if len(robot) and ep.touched:
                row = evaluate_contacts(robot, human9[:, h.human_index], t).row()
            else:  # no ticks, or no glove: nothing to agree with
                row = dict.fromkeys(("f1_pct", "precision_pct", "recall_pct", "onset_ms"), math.nan)
            tracker = h.rec.tracker if ep.live else None
            hands[h.label] = {"hand": h.spec.name, "f1_pct": row["f1_pct"], "precision_pct": row["precision_pct"],
                              "recall_pct": row["recall_pct"], "onset_ms": row["onset_ms"],
                              "completion": None if tracker is None else float(tracker.completion()),
                              "failure": None if tracker is None else tracker.failed(),
                              "retarget_errors": dict(h.errors)}
        stale = {}
        for s in self.sources:
            for k, st in list(s.streams.items()):
                n = st.stale_events - ep.stale0.get(f"{s.uri}/{k}", 0)
                if n:
                    stale[f"{s.uri}/{k}"] = n
            if s.silent:
                stale[f"{s.uri}/(no frames)"] = 1
        return EpisodeSummary(ep.index, ep.path, True, now - ep.started, ep.ticks, reason, hands, stale,
                              self.late_ticks - ep.late0, self._dropped() - ep.dropped0)

    def _decide(self, keep: bool) -> None:
        ep, self._pending = self._pending, None
        if ep is None:
            return
        ep.keep = keep
        if not keep:
            self.recorder.delete(ep.path)
        self._closing.append(ep)
        if keep and self._done():
            self.stop(f"--episodes {self.options.episodes} reached")
        self._report()

    def _report(self, *, final: bool = False) -> None:
        """Summarise the decided episodes, in order, once the recorder has closed their files: a file that failed
        is never reported kept. ``final``: the recorder has finished; a file still open then failed too."""
        while self._closing:
            ep = self._closing[0]
            done = ep.result.done.is_set()
            if not done and not final:
                return
            self._closing.popleft()
            error = ep.result.error if done else f"{ep.path}: the recorder did not finish writing it"
            summary = replace(ep.summary, kept=bool(ep.keep) and error is None, error=error if ep.keep else None,
                              timestamps_replaced=ep.result.timestamps_replaced)
            self.summaries.append(summary)
            if self.on_summary is not None:
                try:
                    self.on_summary(summary)
                except Exception as exc:  # noqa: BLE001 - a report that cannot be shown must not stop the loop
                    log.warning("episode %d: the summary callback failed: %s: %s", ep.index, type(exc).__name__, exc)

    # -- status -----------------------------------------------------------------------------------------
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

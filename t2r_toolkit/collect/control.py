"""The episodes of the live loop: commands from the viewer (start, stop, keep, discard), starting one on the tick's
targets, recording each tick, ending, scoring and reporting it. `Collector` owns the state these methods use."""

from __future__ import annotations

import logging
import math
import queue
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from t2r_toolkit.collect.episodes import Episode, EpisodeSummary
from t2r_toolkit.collect.options import (
    PROGRESS_SUMMARY_S,
)
from t2r_toolkit.hands.spec import HUMAN_REGIONS

log = logging.getLogger(__name__)


class EpisodeControl:
    """The episode half of `Collector` (see the module docstring)."""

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

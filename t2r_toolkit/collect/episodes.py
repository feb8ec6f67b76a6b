"""An episode in progress (`Episode`) and its end-of-episode `EpisodeSummary`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from t2r_toolkit.jsonio import plain


# -- episodes ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EpisodeSummary:
    """What an episode was: its file, length and contact agreement with the human, per hand."""

    index: int
    path: Path
    kept: bool
    duration_s: float
    ticks: int
    stopped_by: str
    hands: dict[str, dict]
    """label -> ``f1_pct``, ``precision_pct``, ``recall_pct``, ``onset_ms``, ``completion`` (None without a task
    tracker), ``failure``."""
    stale: dict[str, int]
    """``uri/stream`` -> times it went stale during the episode."""
    late_ticks: int
    dropped: int
    error: str | None = None
    """Why the file is not whole (never kept then; it holds what was written before), or None."""
    timestamps_replaced: dict[str, dict[str, int]] = field(default_factory=dict)
    """topic -> clock -> messages whose clock was not a time in seconds (written as none / the host's)."""

    def lines(self) -> list[str]:
        state = "FAILED" if self.error else "kept" if self.kept else "discarded"
        out = [(f"episode {self.index}: {self.path.name} {state}, {self.duration_s:.1f} s, {self.ticks} ticks, "
                f"stopped by {self.stopped_by}")]
        if self.error:
            out.append(f"  not kept: {self.error}")
        if not self.ticks:
            out.append("  no hand motion arrived: nothing was simulated")
        for label, h in self.hands.items():
            completion = "" if h["completion"] is None else f", completion {100 * h['completion']:.0f}%"
            failure = f" ({h['failure']})" if h.get("failure") else ""
            out.append(f"  {label}: contact agreement with the human F1 {_pct(h['f1_pct'])}, precision "
                       f"{_pct(h['precision_pct'])}, recall {_pct(h['recall_pct'])}{completion}{failure}")
        if self.stale:
            out.append("  stale: " + ", ".join(f"{k} x{v}" for k, v in self.stale.items()))
        if self.late_ticks or self.dropped:
            out.append(f"  late ticks {self.late_ticks}, dropped frames {self.dropped}")
        if self.timestamps_replaced:
            out.append("  clocks not in seconds, replaced: " + ", ".join(
                f"{topic} {clock} x{n}" for topic, clocks in self.timestamps_replaced.items()
                for clock, n in clocks.items()))
        return out

    def as_dict(self) -> dict:
        """JSON values (NaN as None)."""
        return plain({"index": self.index, "path": str(self.path), "kept": self.kept,
                      "duration_s": self.duration_s, "ticks": self.ticks, "stopped_by": self.stopped_by,
                      "hands": self.hands, "stale": self.stale, "late_ticks": self.late_ticks,
                      "dropped": self.dropped, "error": self.error, "timestamps_replaced": self.timestamps_replaced})


def _pct(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.1f}%"


class Episode:
    def __init__(self, index: int, path: Path, started: float, stale0: dict[str, int], late0: int, dropped0: int):
        self.index, self.path, self.started = index, path, started
        self.ticks = 0
        self.t: list[float] = []
        self.human: list[np.ndarray] = []
        self.robot: dict[str, list[np.ndarray]] = {}
        self.stale0, self.late0, self.dropped0 = stale0, late0, dropped0
        self.live = False
        """True once every hand was reset onto this episode's first targets."""
        self.summary: EpisodeSummary | None = None
        self.touched = 0
        """Ticks that had the glove's touch (without any, agreement with the human is not scored)."""
        self.result = None
        """The recorder's `FileResult` of the episode's file."""
        self.keep: bool | None = None
        """The decision, once made (the summary is final once the file is closed too)."""
        self.thresholds_written = False
        self.next_progress = 0.0
        """Episode time [s] of the next provisional ``collect_summary`` written to the file."""

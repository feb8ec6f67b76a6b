"""What the live loop measures and publishes: per-stage latency (`Timings`), and the viewer's snapshot of a tick
(`LiveState`, one `HandView` per hand)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from t2r_toolkit.collect.options import (
    STAGES,
)
from t2r_toolkit.types import HandMotionFrame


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
    frame_t_host: float = math.nan
    """`time.time` [s] at which the hand frame this pose follows from reached the machine (NaN: unknown)."""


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
    t_host: float = math.nan
    """`time.time` [s] when the tick published this state."""

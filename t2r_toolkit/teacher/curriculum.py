"""The guided-to-free dynamics curriculum (paper stage 3), per demonstration.

Each demonstration of T frames is split at T_f (``free_until``, a frame index): frames up to T_f evolve by physics,
later ones are held on the reference (`t2r_toolkit.reconstruct.Reconstructor`'s guided hold). The environment
reports each *free segment* it finishes (an episode's frames from its start up to T_f, or up to the end once all is
free) with whether the object stayed within the tolerances; when ``success_rate`` of the last ``window`` segments of
a demonstration did, its T_f moves on by ``step`` of the demonstration, until T_f = T - 1 (the whole trajectory is
free).

    cur = GuidedToFree(lengths=[150, 180], cfg=CurriculumConfig())
    cur.guided(demo_ids, frames)        # (N,) bool: hold the object for these target frames
    cur.record(demo_ids, success)       # -> demos whose T_f advanced
"""

from __future__ import annotations

from collections import deque

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.teacher.config import CurriculumConfig


class GuidedToFree:
    def __init__(self, lengths, cfg: CurriculumConfig):
        self.lengths = np.asarray(lengths, int)
        if self.lengths.ndim != 1 or len(self.lengths) == 0 or (self.lengths < 2).any():
            raise T2RError(f"curriculum: every demonstration needs at least 2 frames, got lengths {self.lengths}")
        self.cfg = cfg
        last = self.lengths - 1
        if cfg.enabled:
            self.free_until = np.clip(np.round(cfg.initial * last).astype(int), 1, last)
        else:
            self.free_until = last.copy()
        self._outcomes = [deque(maxlen=cfg.window) for _ in self.lengths]
        self.advances = 0
        """How many times some demonstration's T_f moved."""

    @property
    def fraction(self) -> np.ndarray:
        """T_f / (T - 1) per demonstration, in (0, 1]."""
        return self.free_until / (self.lengths - 1)

    @property
    def done(self) -> bool:
        """Every demonstration runs freely from start to end."""
        return bool(np.all(self.free_until >= self.lengths - 1))

    def guided(self, demo: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """(N,) bool: the object is held on its reference when stepping to ``frame`` of ``demo``."""
        return np.asarray(frame) > self.free_until[np.asarray(demo)]

    def record(self, demo, success) -> list[int]:
        """Count finished free segments; returns the demonstrations whose T_f advanced."""
        advanced = []
        if not self.cfg.enabled:
            return advanced
        for d, ok in zip(np.asarray(demo, int).ravel(), np.asarray(success, bool).ravel()):
            window = self._outcomes[d]
            window.append(bool(ok))
            last = self.lengths[d] - 1
            if len(window) == window.maxlen and np.mean(window) >= self.cfg.success_rate and self.free_until[d] < last:
                step = max(1, round(self.cfg.step * last))
                self.free_until[d] = min(last, self.free_until[d] + step)
                window.clear()
                self.advances += 1
                advanced.append(int(d))
        return advanced

    def success_rates(self) -> np.ndarray:
        """Share of controlled segments in each demonstration's current window (NaN when empty)."""
        return np.array([np.mean(w) if w else np.nan for w in self._outcomes])

    def state_dict(self) -> dict:
        return {"free_until": self.free_until.tolist(), "lengths": self.lengths.tolist(),
                "outcomes": [list(w) for w in self._outcomes], "advances": self.advances}

    def load_state_dict(self, state: dict) -> None:
        if list(state["lengths"]) != self.lengths.tolist():
            raise T2RError(f"curriculum state is for demonstrations of {state['lengths']} frames, "
                           f"these have {self.lengths.tolist()}")
        self.free_until = np.asarray(state["free_until"], int)
        for w, saved in zip(self._outcomes, state["outcomes"]):
            w.clear()
            w.extend(bool(x) for x in saved[-self.cfg.window:])
        self.advances = int(state.get("advances", 0))

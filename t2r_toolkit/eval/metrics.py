"""Contact metrics of the paper (appendix "Additional Evaluation Details"), over binary contact sequences.

A contact sequence is ``(T, K)`` bool over the K shared semantic regions. Counts are aggregated over all
time-region pairs (and over demonstrations by adding counts, never by averaging per-demo rates):

    Precision = TP / (TP + FP)    Recall = TP / (TP + FN)
    F1 = 2TP / (2TP + FP + FN)    FPR = FP / (FP + TN)

Contact-onset error: for each trajectory-region pair where *both* sequences have an onset, |t_eval - t_ref|;
the mean over the N valid pairs, in milliseconds. Missing contacts are left to the overlap metrics.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np


def _nan_div(num: float, den: float) -> float:
    return float(num) / den if den else float("nan")


@dataclass(frozen=True)
class ContactCounts:
    """TP/FP/FN/TN over time-region pairs; add two to aggregate."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0

    def __add__(self, other: ContactCounts) -> ContactCounts:
        return ContactCounts(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn)

    @property
    def precision(self) -> float:
        return _nan_div(self.tp, self.tp + self.fp)

    @property
    def recall(self) -> float:
        return _nan_div(self.tp, self.tp + self.fn)

    @property
    def f1(self) -> float:
        return _nan_div(2 * self.tp, 2 * self.tp + self.fp + self.fn)

    @property
    def fpr(self) -> float:
        return _nan_div(self.fp, self.fp + self.tn)

    def as_dict(self) -> dict[str, float]:
        """Counts, and the rates in percent (the paper's units)."""
        return {"tp": self.tp, "fp": self.fp, "fn": self.fn, "tn": self.tn,
                "precision_pct": 100 * self.precision, "recall_pct": 100 * self.recall,
                "f1_pct": 100 * self.f1, "fpr_pct": 100 * self.fpr}


def _check_pair(evaluated: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    evaluated, reference = np.asarray(evaluated, bool), np.asarray(reference, bool)
    if evaluated.shape != reference.shape or evaluated.ndim != 2:
        raise ValueError(f"contact sequences must both be (T, K); got {evaluated.shape} and {reference.shape}")
    return evaluated, reference


def contact_counts(evaluated: np.ndarray, reference: np.ndarray) -> ContactCounts:
    """Counts of ``evaluated`` (T, K) against ``reference`` (T, K)."""
    e, r = _check_pair(evaluated, reference)
    return ContactCounts(tp=int(np.sum(e & r)), fp=int(np.sum(e & ~r)), fn=int(np.sum(~e & r)),
                         tn=int(np.sum(~e & ~r)))


def onset_times(contacts: np.ndarray, t: np.ndarray) -> np.ndarray:
    """First time each region is in contact, ``(K,)`` [s]; NaN for a region never in contact."""
    c = np.asarray(contacts, bool)
    t = np.asarray(t, float)
    if c.ndim != 2 or len(t) != len(c):
        raise ValueError(f"contacts must be (T, K) with T = len(t); got {c.shape} and {t.shape}")
    first = np.argmax(c, axis=0)
    return np.where(c.any(axis=0), t[first], np.nan)


@dataclass(frozen=True)
class OnsetErrors:
    """Absolute onset differences [s] of the valid trajectory-region pairs; add two to aggregate."""

    errors_s: tuple[float, ...] = ()

    def __add__(self, other: OnsetErrors) -> OnsetErrors:
        return OnsetErrors(self.errors_s + other.errors_s)

    @property
    def pairs(self) -> int:
        return len(self.errors_s)

    @property
    def mean_ms(self) -> float:
        return 1000.0 * float(np.mean(self.errors_s)) if self.errors_s else float("nan")


def onset_errors(evaluated: np.ndarray, reference: np.ndarray, t: np.ndarray,
                 t_reference: np.ndarray | None = None) -> OnsetErrors:
    """Onset errors of one trajectory; ``t_reference`` when the reference runs on another clock (aligned time)."""
    e, r = np.asarray(evaluated, bool), np.asarray(reference, bool)
    te = onset_times(e, t)
    tr = onset_times(r, t if t_reference is None else t_reference)
    valid = ~np.isnan(te) & ~np.isnan(tr)
    return OnsetErrors(tuple(float(x) for x in np.abs(te - tr)[valid]))


def object_motion_error(poses: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Object-motion error of ``poses`` (T, 7) against ``reference`` (T, 7).

    ``position_pct``: mean position error normalised by the reference motion magnitude (the largest
    displacement of the reference from its start), in percent; ``position_mm`` and ``rotation_deg`` unnormalised.
    """
    p, r = np.asarray(poses, float), np.asarray(reference, float)
    if p.shape != r.shape or p.ndim != 2 or p.shape[1] != 7:
        raise ValueError(f"poses must both be (T, 7); got {p.shape} and {r.shape}")
    err = np.linalg.norm(p[:, :3] - r[:, :3], axis=1)
    magnitude = np.max(np.linalg.norm(r[:, :3] - r[0, :3], axis=1))
    dot = np.abs(np.sum(p[:, 3:] * r[:, 3:], axis=1) / (np.linalg.norm(p[:, 3:], axis=1) * np.linalg.norm(r[:, 3:], axis=1)))
    angle = 2 * np.arccos(np.clip(dot, 0.0, 1.0))
    return {"position_pct": 100 * _nan_div(float(err.mean()), magnitude), "position_mm": 1000 * float(err.mean()),
            "rotation_deg": float(np.degrees(angle.mean())), "reference_motion_mm": 1000 * float(magnitude)}


@dataclass(frozen=True)
class ContactEvaluation:
    """Counts and onset errors of one or many trajectories (aggregate with `sum` / `+`)."""

    counts: ContactCounts = ContactCounts()
    onsets: OnsetErrors = OnsetErrors()
    trajectories: int = 0
    extra: dict = field(default_factory=dict, compare=False)

    def __add__(self, other: ContactEvaluation) -> ContactEvaluation:
        return ContactEvaluation(self.counts + other.counts, self.onsets + other.onsets,
                                 self.trajectories + other.trajectories)

    def row(self) -> dict[str, float]:
        """The paper's columns: F1 %, onset ms, FPR % (plus precision and recall)."""
        return {"f1_pct": 100 * self.counts.f1, "onset_ms": self.onsets.mean_ms, "fpr_pct": 100 * self.counts.fpr,
                "precision_pct": 100 * self.counts.precision, "recall_pct": 100 * self.counts.recall,
                "onset_pairs": self.onsets.pairs, "trajectories": self.trajectories}


def evaluate_contacts(evaluated: np.ndarray, reference: np.ndarray, t: np.ndarray,
                      t_reference: np.ndarray | None = None) -> ContactEvaluation:
    return ContactEvaluation(contact_counts(evaluated, reference), onset_errors(evaluated, reference, t, t_reference),
                             trajectories=1)


def aggregate(evaluations: Iterable[ContactEvaluation]) -> ContactEvaluation:
    """Pool counts and onset pairs over trajectories (the paper aggregates over pairs, not per-trajectory means)."""
    return sum(evaluations, ContactEvaluation())

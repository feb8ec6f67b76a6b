"""Feature statistics as LeRobot reads them (``meta/stats.json``, the episodes' ``stats/<feature>/<stat>``).

Every feature gets ``min max mean std count q01 q10 q50 q90 q99``: per element for vectors (shape (n,)), per
colour channel in [0, 1] for images (shape (3, 1, 1), over a pixel sample of every frame). Vector statistics of a
dataset are exact (computed over all of its frames); image statistics of a dataset pool its episodes' (the mean
and variance exactly, the quantiles as count-weighted means, as LeRobot pools them).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
STATS = ("min", "max", "mean", "std", "count") + tuple(f"q{round(100 * q):02d}" for q in QUANTILES)
IMAGE_STRIDE = 8
"""Pixels sampled for image statistics: every 8th row and column of every frame (1200 of a 320 x 240 frame)."""

Stats = dict[str, np.ndarray]


def vector_stats(values: np.ndarray) -> Stats:
    """Statistics of (N, n) values per element (booleans as 0 / 1); ``count`` is (1,) = N."""
    x = np.asarray(values, np.float64).reshape(len(values), -1)
    out = {"min": x.min(axis=0), "max": x.max(axis=0), "mean": x.mean(axis=0), "std": x.std(axis=0),
           "count": np.array([len(x)], np.int64)}
    for q, value in zip(QUANTILES, np.quantile(x, QUANTILES, axis=0)):
        out[f"q{round(100 * q):02d}"] = value
    return out


class ImageStats:
    """Running per-channel statistics of RGB frames (values in [0, 1]); ``count`` is the number of frames."""

    def __init__(self, stride: int = IMAGE_STRIDE):
        self.stride = stride
        self.frames = 0
        self.samples: list[np.ndarray] = []

    def add(self, rgb: np.ndarray) -> None:
        """One (H, W, 3) uint8 frame."""
        self.samples.append(np.asarray(rgb)[::self.stride, ::self.stride].reshape(-1, 3))
        self.frames += 1

    def stats(self) -> Stats:
        x = np.concatenate(self.samples).astype(np.float64) / 255.0
        out = vector_stats(x)
        out = {k: v.reshape(3, 1, 1) for k, v in out.items() if k != "count"}
        out["count"] = np.array([self.frames], np.int64)
        return out


def pool_image_stats(parts: Sequence[Stats]) -> Stats:
    """Dataset statistics of several episodes' image statistics: exact min, max, mean and std (pooled variance),
    count-weighted quantiles."""
    counts = np.array([float(p["count"][0]) for p in parts])
    w = (counts / counts.sum()).reshape(-1, 1, 1, 1)
    means = np.stack([np.asarray(p["mean"], float) for p in parts])
    mean = (w * means).sum(axis=0)
    var = (w * (np.stack([np.asarray(p["std"], float) for p in parts]) ** 2 + (means - mean) ** 2)).sum(axis=0)
    out = {"min": np.min([p["min"] for p in parts], axis=0), "max": np.max([p["max"] for p in parts], axis=0),
           "mean": mean, "std": np.sqrt(var), "count": np.array([int(counts.sum())], np.int64)}
    for key in STATS:
        if key.startswith("q"):
            out[key] = (w * np.stack([np.asarray(p[key], float) for p in parts])).sum(axis=0)
    return out


def to_json(stats: Stats) -> dict[str, list]:
    return {k: np.asarray(v).tolist() for k, v in stats.items()}


def from_json(stats: dict[str, list]) -> Stats:
    return {k: np.asarray(v, np.int64 if k == "count" else np.float64) for k, v in stats.items()}

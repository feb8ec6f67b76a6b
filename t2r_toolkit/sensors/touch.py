"""The human's touch in a demonstration: its glove layout, its recording-specific thresholds, binary contact.

A demonstration names its tactile layout in the metadata (``layout``: a registered name, an attachment, or a
file) and may carry its thresholds (``tactile_thresholds``: ``{"groups": {...}, "regions": {...},
"baseline": [...]}`` or just the per-group mapping). Without them, thresholds are calibrated from the
recording's own unloaded stretch, as the paper does.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.demo.metadata import DemoMetadata
from t2r_toolkit.demo.model import Demo
from t2r_toolkit.errors import T2RError, UnknownNameError
from t2r_toolkit.sensors.layout import TactileLayout, Thresholds, binarize, load_layout, recording_thresholds

TAXELS = "/human/taxels"


@dataclass(frozen=True)
class HumanTouch:
    t: np.ndarray
    """(T,) [s] the taxel stream's clock."""
    contact: np.ndarray
    """(T, 9) bool in the layout's region order, T1..T5, P1..P4."""
    layout: TactileLayout
    thresholds: Thresholds
    source: str
    """Where the thresholds came from (metadata, calibration, layout defaults)."""


def demo_layout(demo: Demo) -> TactileLayout:
    """The layout the metadata names: an attachment of that name, a file path, or a registered layout."""
    name = DemoMetadata.of(demo).layout
    if not name:
        raise T2RError(f"{demo.path or 'demo'}: no tactile layout named in the metadata ('layout')")
    if name in demo.attachments:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / Path(name).name
            path.write_bytes(demo.attachments[name])
            return load_layout(path)
    if Path(name).is_file():
        return load_layout(name)
    from t2r_toolkit.plugins import get_plugins

    try:
        return get_plugins()["tactile_layouts"].get(name)
    except UnknownNameError as exc:
        raise T2RError(f"{demo.path or 'demo'}: metadata layout {name!r}: {exc}") from None


def demo_thresholds(layout: TactileLayout, taxels: np.ndarray, value: Any) -> tuple[Thresholds, str]:
    """Thresholds from the metadata ``value`` when present, else calibrated on the unloaded stretch."""
    if isinstance(value, dict):
        if {"groups", "regions", "baseline"} & set(value):
            baseline = value.get("baseline")
            return Thresholds(groups=value.get("groups", {}), regions=value.get("regions", {}),
                              baseline=None if baseline is None else np.asarray(baseline)), "metadata"
        return Thresholds(groups=value), "metadata"
    try:
        return recording_thresholds(layout, taxels), "calibrated from the recording's unloaded stretch"
    except ValueError as exc:
        return Thresholds.defaults(layout), f"layout defaults ({exc})"


def human_touch(demo: Demo, topic: str = TAXELS) -> HumanTouch:
    """Binary human contact per semantic region over the demonstration's taxel stream."""
    if topic not in demo or len(demo[topic]) == 0:
        raise T2RError(f"{demo.path or 'demo'}: no {topic} stream (the glove)")
    layout = demo_layout(demo)
    stream = demo[topic]
    thresholds, source = demo_thresholds(layout, stream.data, DemoMetadata.of(demo).tactile_thresholds)
    return HumanTouch(stream.t, binarize(layout, stream.data, thresholds), layout, thresholds, source)

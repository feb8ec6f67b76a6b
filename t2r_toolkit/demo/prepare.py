"""A demonstration prepared for the later stages: every stream on the control clock, only the frames where all of
them are known, and the human's touch binarised.

    demo = prepare("pick_cube_pinch_3.mcap", rate_hz=30.0)
    demo.t, demo.keypoints, demo.wrist, demo.object_pose      # (T,), (T, 21, 3), (T, 7), (T, 7)
    demo.touch_on(spec)                                        # (T, K) bool on the hand's tactile regions

Eval, the teacher's data, the offline runner and the export read demonstrations through this, so they all see the
same frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from t2r_toolkit.demo.format import DemoError
from t2r_toolkit.demo.metadata import DemoMetadata
from t2r_toolkit.demo.model import Demo
from t2r_toolkit.demo.reader import read_demo

MOTION = ("/human/keypoints", "/human/wrist", "/object/pose")
"""The streams every prepared demonstration has: hand motion and the object's tracked pose."""
TAXELS = "/human/taxels"


def zero_order_hold(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold of ``values`` (N, ...) sampled at ``t_src`` onto ``t``; before the first sample: the first."""
    order = np.argsort(t_src, kind="stable")
    idx = np.clip(np.searchsorted(t_src[order], t, side="right") - 1, 0, len(order) - 1)
    return values[order][idx]


@dataclass(frozen=True)
class PreparedDemo:
    """A demonstration on one clock at ``rate_hz``, cut to the frames where every stream it needs is known."""

    raw: Demo
    meta: DemoMetadata
    rate_hz: float
    t: np.ndarray
    """(T,) [s] the demonstration's clock at the kept frames."""
    keypoints: np.ndarray
    """(T, 21, 3) [m] operator-frame human keypoints."""
    wrist: np.ndarray
    """(T, 7) T_world_wrist."""
    object_pose: np.ndarray
    """(T, 7) T_world_obj, the tracked pose."""
    human_touch: np.ndarray | None = field(default=None, repr=False)
    """(T, 9) bool, the human's binarised touch on T1..T5, P1..P4 (None without a glove stream)."""

    @property
    def name(self) -> str:
        return Path(self.raw.path).stem if self.raw.path else "demo"

    @property
    def frames(self) -> int:
        return len(self.t)

    def touch_on(self, spec) -> np.ndarray:
        """(T, K) bool: the human's touch on ``spec``'s tactile regions (its paired human regions)."""
        from t2r_toolkit.sensors.robot_tactile import align_to_hand

        if self.human_touch is None:
            raise DemoError(f"{self.meta.source}: no human touch ({TAXELS}) in this demonstration")
        return np.asarray(align_to_hand(self.human_touch, spec), bool)


def prepare(demo: Demo | str | Path, rate_hz: float = 30.0, *, touch: bool = True, purpose: str = "") -> PreparedDemo:
    """Resample ``demo`` at ``rate_hz`` and keep the frames where hand motion, object pose (and the glove, when it
    was recorded) are all known. ``touch``: the glove stream is required (else optional). ``purpose`` ends the
    error of a missing stream ("to train a teacher")."""
    raw = demo if isinstance(demo, Demo) else read_demo(demo)
    source = str(raw.path or "demo")
    needed = MOTION + ((TAXELS,) if touch else ())
    for topic in needed:
        if topic not in raw or len(raw[topic]) < 2:
            raise DemoError(f"{source}: needs the stream {topic}{' ' + purpose if purpose else ''}")
    grid = raw.resample(rate_hz)
    valid = np.ones(len(grid["/human/keypoints"].t), bool)
    for topic in (*MOTION, TAXELS):
        if topic in grid and grid[topic].valid is not None:
            valid &= grid[topic].valid
    if valid.sum() < 2:
        raise DemoError(f"{source}: the streams do not overlap in time")
    t = grid["/human/keypoints"].t[valid]
    human = None
    if TAXELS in raw and len(raw[TAXELS]):
        from t2r_toolkit.sensors.touch import human_touch

        # binarise at the glove's own rate (its thresholds are calibrated over frames of that rate), then hold
        glove = human_touch(raw)
        human = zero_order_hold(glove.t, glove.contact, t)
    return PreparedDemo(raw=raw, meta=DemoMetadata.of(raw), rate_hz=rate_hz, t=t,
                        keypoints=grid["/human/keypoints"].data[valid].astype(float),
                        wrist=grid["/human/wrist"].data[valid].astype(float),
                        object_pose=grid["/object/pose"].data[valid].astype(float), human_touch=human)

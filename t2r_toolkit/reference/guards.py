"""Input guards for retargeting: hand keypoints that would otherwise become a silent garbage trajectory.

Systematic mistakes raise a `T2RError` that names the problem and the fix, before any output is made:
keypoints in millimetres or centimetres, not in the operator frame, or of the other hand. Per-frame glitches
are held (the last output repeats, flagged): missing/NaN keypoints (a tracker that lost the hand) and jumps
(a frame farther from the last accepted one than a hand moves in the time between them). A jump that the next
``confirm`` frames agree with is a re-acquisition (the tracker re-locked: accepted); one they do not is an
outlier (held). After ``max_held`` consecutive held frames a jump is accepted anyway, and missing frames are
marked rejected.

    guard = KeypointGuard(side="right", used=[0, 4, 8], jump_m=0.06, wrist_jump_m=0.15, max_held=15)
    verdict = guard.check(keypoints_wrist, wrist_pose)   # Verdict(accept, status, reason)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from t2r_toolkit.errors import T2RError

WRIST, INDEX_MCP, MIDDLE_MCP, LITTLE_MCP = 0, 5, 9, 17
PALM_KEYPOINTS = (WRIST, INDEX_MCP, MIDDLE_MCP, LITTLE_MCP)
"""Keypoints the checks below need (besides those the hand file uses)."""
HAND_SIZE_M = (0.03, 0.30)
"""Plausible wrist-to-middle-MCP distance [m]: an adult human's is 0.08-0.10 m; the range admits children and
robot-sized inputs."""
WRIST_AT_ORIGIN_M = 0.02
"""Keypoint 0 (the wrist) must lie within this [m] of the operator-frame origin."""
CHIRALITY_MIN = 0.3
"""|chirality| above which the side is certain (1 = an ideal flat palm)."""

Status = Literal["ok", "held", "rejected", "reacquired"]


class KeypointError(T2RError):
    """Hand keypoints that cannot be retargeted as given (units, frame, side, shape)."""


def hand_size(keypoints: np.ndarray) -> float:
    """Wrist-to-middle-finger-MCP distance of (21, 3) keypoints, in their own unit."""
    kp = np.asarray(keypoints, float)
    d = kp[MIDDLE_MCP] - kp[WRIST]
    return math.sqrt(float(d @ d))


def check_units(keypoints: np.ndarray, *, source: str = "keypoints", fix_hint: str = "") -> None:
    """Raise `KeypointError` unless the keypoints are in metres (the wrist-to-middle-MCP distance is plausible)."""
    size = hand_size(keypoints)
    lo, hi = HAND_SIZE_M
    if lo <= size <= hi:
        return
    hint = f" ({fix_hint})" if fix_hint else ""
    for unit, factor in (("millimetres", 1000), ("centimetres", 100)):
        if lo * factor * 0.8 <= size <= hi * factor * 1.2:
            raise KeypointError(f"{source}: the wrist to middle-finger base distance is {size:.1f}, a hand's is "
                                f"0.08-0.10 m: the keypoints look like {unit}; divide them by {factor}{hint}")
    raise KeypointError(f"{source}: the wrist to middle-finger base distance is {size:.4g}, outside "
                        f"{lo}-{hi} m for any hand: expected MANO-order keypoints in metres")


def check_operator_frame(keypoints: np.ndarray, *, source: str = "keypoints") -> None:
    """Raise `KeypointError` unless keypoint 0 (the wrist) is at the origin (the operator frame)."""
    offset = float(np.linalg.norm(np.asarray(keypoints, float)[WRIST]))
    if offset > WRIST_AT_ORIGIN_M:
        raise KeypointError(f"{source}: keypoint 0 (the wrist) is {offset:.3f} m from the origin: keypoints must be "
                            "in the operator frame (wrist at the origin, z to the middle-finger base, x out of the "
                            "palm, y to the thumb of a right hand); give the wrist pose separately (--wrist)")


def chirality(keypoints: np.ndarray) -> float:
    """+1 for a right hand, -1 for a left hand in the operator frame (x out of the palm, z to the middle finger):
    the sign of (index MCP - little MCP) x (middle MCP - wrist) along x, i.e. on which side of the palm normal
    the thumb side of the palm lies. Normalised; near 0 when the palm points are degenerate."""
    kp = np.asarray(keypoints, float)
    across = kp[INDEX_MCP] - kp[LITTLE_MCP]
    along = kp[MIDDLE_MCP] - kp[WRIST]
    norm = np.linalg.norm(across) * np.linalg.norm(along)
    return float(np.cross(across, along)[0] / norm) if norm > 1e-12 else 0.0


def check_side(keypoints: np.ndarray, side: str, *, source: str = "keypoints", hand: str = "the robot hand") -> None:
    """Raise `KeypointError` when the keypoints are of the other hand than ``side`` ("right" | "left")."""
    c = chirality(keypoints)
    found = "right" if c > CHIRALITY_MIN else "left" if c < -CHIRALITY_MIN else None
    if found is not None and found != side:
        raise KeypointError(f"{source}: the keypoints are of a {found} hand (the index side of the palm is on the "
                            f"{'+' if c > 0 else '-'}y side of the operator frame), but {hand} is a {side} hand: "
                            f"retarget to a {found} hand file, or mirror the keypoints (negate y) if the tracker "
                            "mislabelled the hand")


def check_keypoints(keypoints: np.ndarray, side: str, *, source: str = "keypoints", hand: str = "the robot hand",
                    fix_hint: str = "") -> None:
    """All systematic checks of one valid (21, 3) frame: units, operator frame, side."""
    check_units(keypoints, source=source, fix_hint=fix_hint)
    check_operator_frame(keypoints, source=source)
    check_side(keypoints, side, source=source, hand=hand)


KINDS_OF_VALUES = {"b": "booleans", "c": "complex numbers", "m": "time spans", "M": "dates", "O": "Python objects",
                   "S": "bytes", "U": "strings", "V": "structured records"}


def check_real(values: object, *, source: str = "keypoints") -> np.ndarray:
    """``values`` as a float array when they are real numbers (integers or floats), else `KeypointError` naming
    what they are: complex values would lose their imaginary part and strings or records fail later, unnamed."""
    try:
        arr = np.asarray(values)
    except ValueError as exc:  # a ragged nesting of lists
        raise KeypointError(f"{source}: not a regular array of numbers ({exc})") from None
    if arr.dtype.kind not in "iuf":
        what = KINDS_OF_VALUES.get(arr.dtype.kind, f"dtype {arr.dtype}")
        raise KeypointError(f"{source}: expected real numbers (float or integer coordinates), got {what} "
                            f"(dtype {arr.dtype})")
    return arr.astype(float, copy=False)


def check_shape(keypoints: np.ndarray, *, source: str = "keypoints", frames: bool = False) -> np.ndarray:
    """``keypoints`` as a float array of shape (21, 3), or (T, 21, 3) with ``frames``; else `KeypointError`."""
    kp = check_real(keypoints, source=source)
    expected = (21, 3)
    if (kp.shape[1:] if frames else kp.shape) != expected or (frames and kp.ndim != 3):
        want = "(T, 21, 3)" if frames else "(21, 3)"
        raise KeypointError(f"{source}: expected MANO keypoints of shape {want}, got {kp.shape}")
    return kp


@dataclass(frozen=True)
class Verdict:
    """What to do with one frame."""

    accept: bool
    status: Status
    reason: str | None = None


class KeypointGuard:
    """Per-frame checks of a keypoint stream (stateful: it remembers the last accepted frame).

    ``used``: the MANO indices the retargeter needs (a NaN in any other keypoint is ignored).
    The first valid frame (and the first after `reset`) gets the systematic checks, which raise."""

    def __init__(self, *, side: str, used: Sequence[int], jump_m: float, wrist_jump_m: float, max_held: int,
                 hand: str = "the robot hand", check_wrist: bool = False, confirm: int = 2):
        self.side = side
        self.used = np.array(sorted(set(used) | set(PALM_KEYPOINTS)))
        self.jump_m, self.wrist_jump_m, self.max_held = jump_m, wrist_jump_m, max_held
        self.confirm = confirm
        """Consecutive frames that must agree with a jumped frame before it is taken as a re-acquisition."""

        self.hand = hand
        self.check_wrist = check_wrist
        self.reset()

    def reset(self) -> None:
        self._last: np.ndarray | None = None
        self._last_wrist: np.ndarray | None = None
        self._missing = 0
        """Frames without usable keypoints since the last accepted one: the hand moved meanwhile."""
        self._prev: tuple[np.ndarray, np.ndarray | None] | None = None
        """The accepted frame before the last one (keypoints, wrist)."""
        self._candidate: tuple[np.ndarray, np.ndarray | None, int] | None = None
        """A jumped frame (keypoints, wrist, frames that agreed with it so far), waiting for confirmation."""
        self._size = 0.0
        self.held = 0
        """Consecutive held frames so far."""

    def _hold(self, reason: str, *, reacquire: bool = False) -> Verdict:
        self.held += 1
        if self.held > self.max_held:
            if reacquire:
                return Verdict(True, "reacquired", f"{reason}: accepted after {self.max_held} held frames")
            return Verdict(False, "rejected", f"{reason} for {self.held} frames")
        return Verdict(False, "held", reason)

    def check(self, keypoints: np.ndarray, wrist: np.ndarray | None = None, side: str | None = None) -> Verdict:
        """Judge one frame: (21, 3) [m] operator-frame keypoints, and the (7,) wrist pose when it is used."""
        kp = check_shape(keypoints)
        if side is not None and side != self.side:
            raise KeypointError(f"the hand-motion frames are labelled {side!r} but {self.hand} is a {self.side} "
                                "hand: retarget to a hand file of the same side")
        used = kp[self.used]
        if not np.isfinite(used).all():
            bad = self.used[~np.isfinite(used).all(axis=1)]
            names = ", ".join(str(int(i)) for i in bad[:6]) + (", ..." if len(bad) > 6 else "")
            self._missing += 1
            return self._hold(f"missing keypoints ({names})")
        if self.check_wrist and (wrist is None or np.shape(wrist) != (7,) or not np.isfinite(wrist).all()
                                 or not 0.5 < math.sqrt(float(np.dot(wrist[3:], wrist[3:]))) < 2.0):
            self._missing += 1
            return self._hold("missing or invalid wrist pose")
        if self._last is None:
            check_keypoints(kp, self.side, hand=self.hand)
            return self._accept(kp, wrist, "ok")
        size = hand_size(kp)
        if not 0.5 < size / self._size < 2.0:
            return self._hold(f"implausible hand size ({size:.3f} m, was {self._size:.3f} m)")
        # the bounds are per frame: after frames without keypoints (a dropout) the hand may have moved that much more
        jump = self._jump(kp, wrist, self._last, self._last_wrist, 1.0 + self._missing)
        if jump is not None and self._prev is not None and \
                self._jump(kp, wrist, self._prev[0], self._prev[1], 1.0 + self._missing) is None:
            jump = None  # the last accepted frame was the outlier (one just under the bounds): this one is fine
        if jump is None:
            self._candidate = None
            return self._accept(kp, wrist, "ok")
        # a jump: the re-lock of a tracker if the next frames agree with it, an outlier if they do not
        cand = self._candidate
        if cand is not None and self._jump(kp, wrist, cand[0], cand[1], 1.0) is None:
            agreed = cand[2] + 1
            if agreed >= self.confirm:
                self._candidate = None
                return self._accept(kp, wrist, "reacquired", f"{jump}: {agreed} frames agree")
            self._candidate = (kp.copy(), None if wrist is None else np.array(wrist, float), agreed)
        else:
            self._candidate = (kp.copy(), None if wrist is None else np.array(wrist, float), 0)
        verdict = self._hold(jump, reacquire=True)
        if verdict.accept:
            self._candidate = None
            return self._accept(kp, wrist, "reacquired", verdict.reason)
        return verdict

    def _jump(self, kp: np.ndarray, wrist: np.ndarray | None, last: np.ndarray, last_wrist: np.ndarray | None,
              frames: float) -> str | None:
        """Why ``kp`` (and ``wrist``) is a jump from ``last`` over ``frames`` frames, or None when it is not."""
        step = kp[self.used] - last[self.used]
        step *= step
        jump = math.sqrt(float((step[:, 0] + step[:, 1] + step[:, 2]).max()))
        if jump > self.jump_m * frames:
            return f"keypoint jump of {jump:.3f} m"
        if self.check_wrist and last_wrist is not None and wrist is not None:
            d = np.asarray(wrist)[:3] - last_wrist[:3]
            move = math.sqrt(float(d @ d))
            if move > self.wrist_jump_m * frames:
                return f"wrist jump of {move:.3f} m"
        return None

    def _accept(self, kp: np.ndarray, wrist: np.ndarray | None, status: Status, reason: str | None = None) -> Verdict:
        self._prev = None if self._last is None or status == "reacquired" else (self._last, self._last_wrist)
        self._last = kp.copy()
        self._last_wrist = None if wrist is None else np.array(wrist, float)
        self._missing = 0
        if status == "ok" and self._size == 0.0 or status == "reacquired":
            self._size = hand_size(kp)
        self.held = 0
        return Verdict(True, status, reason)

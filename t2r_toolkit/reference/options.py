"""Options of the kinematic reference (`RetargetOptions`) and the object-aware preset `OBJECT_AWARE`."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Literal

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import MAX_SCALE, HandSpec


class OptionsError(T2RError):
    """A retargeting option is out of range."""


@dataclass(frozen=True, kw_only=True)
class RetargetOptions:
    """How the kinematic reference maps human motion to a robot hand (keyword-only; None = the hand file's)."""

    scale: float | None = None
    """Human keypoint vectors (about the wrist) are multiplied by this; None: the hand file's ``retarget.scale``."""
    lowpass_cutoff_hz: float | None = None
    """First-order low-pass on the targets (keypoints and wrist pose) [Hz]; None: the hand file's; 0: off."""
    posture_cost: float | None = None
    """Weight of the posture task (pulls towards the rest pose) relative to a keypoint of weight 1 whose error is
    measured in hand lengths; None: the hand file's ``retarget.posture_cost``."""
    wrist: Literal["free", "fixed"] = "free"
    """free: the floating base follows T_world_wrist · T_wrist_base; fixed: fingers only, in the base frame."""
    keypoints: Literal["all", "tips"] = "all"
    """all: every correspondence of the hand file; tips: its fingertips only (as the peers' vector retargeting: the
    fingers' shape is then free, which reaches out-of-scale targets better)."""
    tip_offset: Literal["origin", "surface"] = "origin"
    """origin: fingertip keypoints drive the declared frames; surface: the point of the tip's collision surface
    furthest along the finger (the human tip keypoint lies on the skin)."""
    pinch: bool = True
    """DexPilot-style pinch projection: close the thumb and a fingertip when the human pinches."""
    pinch_close_m: float = 0.03
    """Human thumb-to-fingertip distance [m] at and below which the robot tips are brought together."""
    pinch_open_m: float = 0.05
    """Distance [m] at and above which the targets are the plain scaled keypoints (linear blend between)."""
    pinch_gap_m: float = 0.0
    """Distance [m] left between the two tip targets of a full pinch (collision avoidance keeps the pads apart)."""
    collision: bool = True
    """Keep different fingers, and fingers and palm, apart (velocity-damper limits on the collision geoms)."""
    collision_min_distance_m: float = 0.002
    collision_detection_m: float = 0.01
    """Geom pairs closer than this [m] get a limit row."""
    collision_gain: float = 0.85
    """Fraction (0, 1] of the remaining distance a pair may close per iteration."""
    object_min_distance_m: float = 0.001
    """[m] the hand keeps this far from the object (``obstacle``); with ``contact_targets``, every finger link but
    the last of a finger on its contact target (see `OBJECT_AWARE`)."""
    fixture_clearance_m: float = 0.012
    """[m] the whole hand keeps this far from the scene's fixtures (``fixtures``: the table, a board, a cabinet), and
    fingertip targets closer than this are moved out to it. A position-controlled finger lags a fast target by up to
    ~6 mm (LEAP); a pad that touches the table is held there by friction, and the floating base held up by it
    presses it in with its gain (2000 N/m times its 15-25 mm lag: 40-50 N, 5 mm deep), past the tasks' safety
    limit. With 4 and 8 mm the synthetic wipe on LEAP still stopped so; with 12 mm none of the four tasks did."""
    contact_targets: bool = False
    """Object-aware fingertips (needs the object: ``obstacle`` and its pose every frame): a fingertip the human
    holds within ``contact_open_m`` of the object's surface is drawn to the surface point nearest the human's own
    (unscaled) tip, ``contact_squeeze_m`` inside it. The plain targets scale the human's grasp about the wrist, so
    on a hand larger than the human's they open the grasp by the scale (the human's 6.5-8 cm between thumb and
    index keypoints on a 6 cm cube become 8-10 cm at scale 1.25) and a position-controlled hand never presses.
    The last link of a finger on its contact target then does not avoid the object (the rest of the hand does).
    Needs ``tip_offset='surface'``; the object-aware reference is `OBJECT_AWARE`."""
    contact_close_m: float = 0.015
    """Human tip to object surface distance [m] at and below which the tip target is the contact target."""
    contact_open_m: float = 0.03
    """Distance [m] at and above which the tip target is the plain one (linear blend between)."""
    contact_squeeze_m: float = 0.01
    """Depth [m] of the contact target inside the object: a PD-controlled finger presses with about its joint
    stiffness times the angle this depth takes (LEAP: ~0.3 N at the tip per millimetre)."""
    iterations: int = 3
    """Most solver iterations per frame (warm-started); fewer once the keypoints are within ``tolerance_m``, the
    objective gains less than ``converged`` or a step is below ``step_tolerance``."""
    first_iterations: int = 100
    """Iterations per seed of a ``search`` cold start (the first frame, and after a reset)."""
    cold_start: Literal["search", "fast"] = "search"
    """search (the default): solve from ``cold_seeds`` seeds (the nearest of a table of forward-kinematics samples
    per finger, the current pose, mid-range, random) and keep each finger's best: 35-115 ms on LEAP's human inputs.
    fast: from the table's seed alone, 10 iterations (3-5 ms; retries for a finger just short of its targets), and
    the search where that leaves fingers penetrating or one just short of reachable targets (about 1 cold start in
    12 on LEAP's human inputs). Not the default: its other branches gave 2 of 16 synthetic episodes a safety stop
    where the search gave none (see docs/retargeting.md)."""
    cold_tolerance_m: float = 5e-4
    """A search cold start stops trying seeds once every finger's keypoints are this close [m]."""
    cold_seeds: int = 8
    """Seeds of a search cold start: joint limits give single-seed IK local minima on strongly flexed fingers."""
    step_tolerance: float = 2e-4
    """[rad] stop iterating a frame once the largest joint step is below this."""
    tolerance_m: float = 2.5e-4
    """[m] stop iterating a frame once every weighted keypoint is this close to its target."""
    converged: float = 1e-3
    """Stop iterating a frame once an iteration lowers the objective by less than this fraction (a compromise
    between unreachable targets has been found). 3e-3 would save 10-20 % of the iterations on LEAP with a fixed
    wrist (fingertip error within 0.07 mm) but costs 3.6 mm of median fingertip error with a free wrist."""
    max_step: float = 0.15
    """[rad] (or [m] for slides) largest joint step of one iteration: keeps the collision rows' linearisation valid
    (a finger moves at most about a centimetre per iteration) and cold starts from tunnelling through fingers."""
    damping: float = 1e-4
    """Levenberg-Marquardt damping on every joint step."""
    lm_damping: float = 0.1
    """Error-scaled damping of the keypoint tasks (steadies unreachable targets)."""
    limit_gain: float = 0.95
    wrist_cost: float = 30.0
    """Weight of the base (wrist) task relative to a keypoint of weight 1 (free wrist): the floating base moves off
    the wrist only a little, to help fingers that cannot reach. ``math.inf``: the base is exactly
    T_world_wrist · T_wrist_base and the fingers are solved in its frame (no floating base in the IK; faster)."""
    jump_m: float = 0.06
    """A keypoint moving more than this [m] from the last accepted frame is a jump: the output is held."""
    wrist_jump_m: float = 0.15
    """The same for the wrist position [m] (free wrist)."""
    max_base_step_m: float = 0.05
    """[m] the most the base (wrist) output moves in one frame (free wrist), after holds and re-acquisitions too:
    the output catches up with the wrist over a few frames. The synthetic demonstrations' wrist moves up to 20 mm
    a frame at 30 Hz (1.5 m/s at this bound)."""
    max_base_step_rad: float = 0.3
    """[rad] the same for the base's rotation (the demonstrations' wrist turns up to 0.10 rad a frame at 30 Hz)."""
    max_held: int = 15
    """After this many consecutive held frames: a jump is accepted as a re-acquisition; missing keypoints
    mark the frames rejected (the output stays held)."""
    fused_tasks: bool = True
    """One mink task for all keypoints (same QP as one FrameTask each, several times faster)."""

    def __post_init__(self) -> None:
        for f in fields(self):  # inf/nan pass the comparisons below (and crash MuJoCo: inf scale -> SIGSEGV)
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value) and not (f.name == "wrist_cost" and value == math.inf):
                raise OptionsError(f"retarget option {f.name} must be a finite number, got {value!r}")
        if self.scale is not None and self.scale > MAX_SCALE:
            raise OptionsError(f"retarget option scale must be at most {MAX_SCALE:g}, got {self.scale!r}")
        positive = ("pinch_close_m", "pinch_open_m", "contact_close_m", "contact_open_m", "collision_detection_m",
                    "collision_gain", "jump_m", "wrist_jump_m", "step_tolerance", "limit_gain", "max_step",
                    "tolerance_m", "converged", "max_base_step_m", "max_base_step_rad")
        for name in positive:
            if not getattr(self, name) > 0:
                raise OptionsError(f"retarget option {name} must be > 0, got {getattr(self, name)!r}")
        for name in ("damping", "lm_damping", "wrist_cost", "pinch_gap_m", "collision_min_distance_m",
                     "object_min_distance_m", "fixture_clearance_m", "contact_squeeze_m"):
            if not getattr(self, name) >= 0:
                raise OptionsError(f"retarget option {name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("scale", "posture_cost"):
            value = getattr(self, name)
            if value is not None and not value > 0 and not (name == "posture_cost" and value == 0):
                raise OptionsError(f"retarget option {name} must be > 0, got {value!r}")
        if self.lowpass_cutoff_hz is not None and not self.lowpass_cutoff_hz >= 0:
            raise OptionsError(f"retarget option lowpass_cutoff_hz must be >= 0 (0 = off), got {self.lowpass_cutoff_hz!r}")
        if self.pinch_open_m <= self.pinch_close_m:
            raise OptionsError(f"pinch_open_m ({self.pinch_open_m}) must exceed pinch_close_m ({self.pinch_close_m})")
        if self.contact_open_m <= self.contact_close_m:
            raise OptionsError(f"contact_open_m ({self.contact_open_m}) must exceed contact_close_m "
                               f"({self.contact_close_m})")
        if self.contact_targets and self.tip_offset != "surface":
            raise OptionsError("contact_targets put the fingertips' surface on the object: set tip_offset='surface'")
        if self.collision_gain > 1 or self.limit_gain > 1:
            raise OptionsError("collision_gain and limit_gain must be in (0, 1]")
        for name, valid in (("wrist", ("free", "fixed")), ("tip_offset", ("origin", "surface")),
                            ("cold_start", ("search", "fast")),
                            ("keypoints", ("all", "tips"))):
            if getattr(self, name) not in valid:
                raise OptionsError(f"retarget option {name} must be one of {', '.join(valid)}, got {getattr(self, name)!r}")
        if min(self.iterations, self.first_iterations, self.max_held, self.cold_seeds) < 1:
            raise OptionsError("iterations, first_iterations, cold_seeds and max_held must be >= 1")

    def resolved(self, spec: HandSpec) -> RetargetOptions:
        """These options with every None replaced by the hand file's ``[retarget]`` default."""
        cutoff = self.lowpass_cutoff_hz
        if cutoff is None:
            cutoff = spec.retarget.lowpass_cutoff_hz or 0.0
        return replace(self, scale=self.scale or spec.retarget.scale, lowpass_cutoff_hz=cutoff,
                       posture_cost=spec.retarget.posture_cost if self.posture_cost is None else self.posture_cost)


OBJECT_AWARE = RetargetOptions(tip_offset="surface", contact_targets=True, object_min_distance_m=0.008)
"""The object-aware kinematic reference (``kinematic:contact`` in `t2r eval` and `t2r collect`, the teachers'
default): fingertips the human holds on the object are put on it; the rest of the hand keeps 8 mm from it. A robot
hand larger than the human's puts the links of the fingers curled beside the object inside it (the synthetic pick:
LEAP's middle finger 10-13 mm deep), and a tracked object, held on its pose, then shoves the hand onto the table
(hundreds to thousands of newtons); 1 mm left a lagging finger caught on the object's edge."""

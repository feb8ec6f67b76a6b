"""Named hand postures and grasp styles for scripted demonstrations.

A `GraspStyle` has three postures, joint targets [rad] of the 20 hand joints (`JOINT_NAMES`; DIPs follow PIPs):
``open`` (the relaxed hand approaching), ``preshape`` (formed for the object, ~5 cm between the pads) and
``closed`` (past where the pads would meet, so the position actuators squeeze whatever is in between). Its
``fingers`` close onto the object; the others hold their preshape. `close` interpolates preshape -> closed
(one alpha, or one per finger); `GraspCloser` advances each participating finger until it touches, then
squeezes a little further, so a task can close the hand around an object of any size:

    style = GRASPS["pinch"]
    closer = GraspCloser(style)
    for step in ...:
        hand.set_targets(data, closer.update(reader.tip_forces(data), dt))
        mujoco.mj_step(model, data)

Styles and the tactile pattern each makes: ``pinch`` (thumb and index pads: T1, T2), ``tripod`` (thumb, index,
middle: T1-T3), ``power`` (all fingers wrap and the object rests on the palm: T1-T5 with P1-P4),
``lateral`` (the thumb pad on the radial side of the curled index: T1 and the index's side, no palm).
The postures were fitted on the average hand (`HumanHandParams()`) so that the pads meet within the joints'
mid ranges; joint angles do not change with ``scale``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from t2r_toolkit.errors import UnknownNameError
from t2r_toolkit.synth.human.glove import FINGERS
from t2r_toolkit.synth.human.model import JOINT_NAMES

_FINGER_OF = np.array([FINGERS.index(n.split("_")[0]) for n in JOINT_NAMES])  # joint -> finger index


def posture(targets: Mapping[str, float]) -> np.ndarray:
    """Joint targets by name -> ``(20,)`` [rad] in `JOINT_NAMES` order (unnamed joints 0; DIPs are coupled
    to their PIPs by `HumanHand.set_targets`)."""
    q = np.zeros(len(JOINT_NAMES))
    for name, value in targets.items():
        if name not in JOINT_NAMES:
            raise UnknownNameError("human hand joint", name, list(JOINT_NAMES))
        q[JOINT_NAMES.index(name)] = value
    q.flags.writeable = False
    return q


def _fingers(**per_finger: tuple[float, float, float]) -> dict[str, float]:
    """``index=(spread, mcp, pip)`` ... -> joint targets."""
    out = {}
    for f, (spread, mcp, pip) in per_finger.items():
        out.update({f"{f}_mcp_abd": spread, f"{f}_mcp_flex": mcp, f"{f}_pip": pip})
    return out


def _thumb(cmc_abd: float, cmc_flex: float, mcp: float, ip: float) -> dict[str, float]:
    return {"thumb_cmc_abd": cmc_abd, "thumb_cmc_flex": cmc_flex, "thumb_mcp": mcp, "thumb_ip": ip}


OPEN = {**_thumb(0.3, -0.1, 0.05, 0.05), **_fingers(index=(0.05, 0.1, 0.15), middle=(0.0, 0.1, 0.15),
                                                     ring=(0.05, 0.12, 0.15), little=(0.1, 0.15, 0.15))}
"""A relaxed, slightly flexed open hand (the approach posture of every style)."""
FLAT = {}
"""Every joint at 0: the flat hand of the operator-frame definition."""
_TUCKED = _fingers(middle=(0.0, 0.35, 0.5), ring=(0.0, 0.45, 0.6), little=(0.0, 0.55, 0.7))  # out of a pinch's way
_CURLED = _fingers(middle=(0.0, 1.0, 1.4), ring=(0.0, 1.05, 1.4), little=(0.0, 1.1, 1.4))  # a loose fist


@dataclass(frozen=True)
class GraspStyle:
    """A grasp: three postures ``(20,)`` [rad] and which fingers (and whether the palm) touch the object."""

    name: str
    fingers: tuple[str, ...]
    """The fingers that close onto the object, thumb..little order."""
    palm: bool
    """Whether the object is held against the palm."""
    open: np.ndarray
    preshape: np.ndarray
    closed: np.ndarray
    description: str = ""
    _moving: np.ndarray = field(default=None, repr=False)

    def __post_init__(self) -> None:
        unknown = [f for f in self.fingers if f not in FINGERS]
        if unknown:
            raise UnknownNameError("finger", unknown[0], list(FINGERS))
        object.__setattr__(self, "_moving", np.isin(_FINGER_OF, [FINGERS.index(f) for f in self.fingers]))

    @property
    def finger_mask(self) -> np.ndarray:
        """(5,) bool, thumb..little: the participating fingers."""
        return np.array([f in self.fingers for f in FINGERS])

    def approach(self, beta: float) -> np.ndarray:
        """Open (``beta = 0``) -> preshape (``beta = 1``) [rad]."""
        b = float(np.clip(beta, 0.0, 1.0))
        return self.open + b * (self.preshape - self.open)

    def close(self, alpha: float | np.ndarray) -> np.ndarray:
        """Preshape (``alpha = 0``) -> closed (``alpha = 1``) [rad] for the participating fingers; ``alpha`` a
        scalar or ``(5,)`` per finger (thumb..little). Other fingers move with ``alpha`` too (their closed
        posture is their preshape unless the style curls them)."""
        a = np.clip(np.broadcast_to(np.asarray(alpha, float), (len(FINGERS),)), 0.0, 1.0)[_FINGER_OF]
        return self.preshape + a * (self.closed - self.preshape)


def _style(name, fingers, palm, preshape, closed, description) -> GraspStyle:
    return GraspStyle(name, tuple(fingers), palm, posture(OPEN), posture(preshape), posture(closed), description)


GRASPS: Mapping[str, GraspStyle] = MappingProxyType({s.name: s for s in (
    _style("pinch", ("thumb", "index"), False,
           {**_thumb(0.95, -0.40, -0.03, 0.02), **_fingers(index=(-0.07, 0.37, 0.35)), **_TUCKED},
           # the pads meet at about alpha 0.75; closed lies ~12 mm past that
           {**_thumb(0.91, 0.20, -0.09, -0.22), **_fingers(index=(-0.05, 0.96, 0.65)), **_TUCKED},
           "thumb and index pads (pulp pinch); the other fingers tucked"),
    _style("tripod", ("thumb", "index", "middle"), False,
           {**_thumb(1.13, -0.40, -0.05, 0.0), **_fingers(index=(0.0, 0.43, 0.38), middle=(-0.05, 0.43, 0.40)),
            **_fingers(ring=(0.0, 0.5, 0.7), little=(0.0, 0.6, 0.8))},
           {**_thumb(1.10, 0.20, -0.10, -0.26), **_fingers(index=(-0.1, 0.88, 0.75), middle=(0.1, 0.85, 0.95)),
            **_fingers(ring=(0.0, 0.5, 0.7), little=(0.0, 0.6, 0.8))},
           "thumb pad against the index and middle pads (writing, small round objects)"),
    _style("power", FINGERS, True,
           {**_thumb(-0.2, -0.3, 0.0, 0.0), **_fingers(index=(0.0, 0.3, 0.4), middle=(0.0, 0.3, 0.4),
                                                       ring=(0.0, 0.3, 0.4), little=(0.0, 0.3, 0.4))},
           {**_thumb(0.9, 0.5, 0.6, 0.7), **_fingers(index=(0.0, 1.5, 1.8), middle=(0.0, 1.5, 1.8),
                                                     ring=(0.0, 1.5, 1.8), little=(0.0, 1.5, 1.8))},
           "every finger wraps the object against the palm, the thumb closes over it (handles, bottles)"),
    _style("lateral", ("thumb", "index"), False,
           {**_thumb(-0.26, 0.16, 0.01, -0.26), **_fingers(index=(0.0, 0.65, 1.25)), **_CURLED},
           {**_thumb(0.24, 0.21, 0.37, 0.20), **_fingers(index=(0.0, 0.65, 1.25)), **_CURLED},
           "the thumb pad presses the object onto the radial side of the curled index (keys, cards)"),
)})
"""The built-in grasp styles by name."""


def grasp(name: str) -> GraspStyle:
    """The style ``name`` (one of `GRASPS`)."""
    if name not in GRASPS:
        raise UnknownNameError("grasp style", name, list(GRASPS))
    return GRASPS[name]


class GraspCloser:
    """Closes a style around an object: each participating finger advances from its preshape until its
    contact force reaches ``touch`` [N], then goes ``squeeze`` (in alpha) further and stays.

    ``speed`` [1/s]: alpha per second while closing (1.5: preshape to closed in ~0.7 s, an unhurried grasp).
    """

    def __init__(self, style: GraspStyle, *, speed: float = 1.5, squeeze: float = 0.15, touch: float = 0.2):
        self.style = style
        self.speed, self.squeeze, self.touch = speed, squeeze, touch
        self.alpha = np.zeros(len(FINGERS))
        self.contact_alpha = np.full(len(FINGERS), np.nan)
        """(5,) the alpha at which each finger first touched (nan: not yet)."""

    @property
    def done(self) -> bool:
        """Every participating finger has touched and reached its squeeze, or is fully closed."""
        m = self.style.finger_mask
        goal = np.where(np.isnan(self.contact_alpha), 1.0, np.minimum(1.0, self.contact_alpha + self.squeeze))
        return bool(np.all(self.alpha[m] >= goal[m] - 1e-9))

    def update(self, finger_forces: np.ndarray, dt: float) -> np.ndarray:
        """Advance by ``dt`` [s] given each finger's contact force ``(5,)`` [N] (thumb..little; usually its
        fingertip's, `GloveReader.tip_forces`); returns the joint targets ``(20,)`` [rad]."""
        f = np.asarray(finger_forces, float)[: len(FINGERS)]
        m = self.style.finger_mask
        new_touch = m & np.isnan(self.contact_alpha) & (f >= self.touch)
        self.contact_alpha[new_touch] = self.alpha[new_touch]
        goal = np.where(np.isnan(self.contact_alpha), 1.0, np.minimum(1.0, self.contact_alpha + self.squeeze))
        step = np.where(m, self.speed * dt, 0.0)
        self.alpha = np.minimum(self.alpha + step, np.where(m, goal, 0.0))
        return self.style.close(self.alpha)

"""Anthropometry of the simulated demonstrator: bone lengths, flesh radii, and random plausible people.

All lengths are for an average adult RIGHT hand at ``scale = 1`` [m], in the operator frame (origin at the
wrist joint centre, z towards the middle MCP, x palmar, y towards the thumb); the model multiplies every length
by ``scale`` and mirrors y for a left hand. Sources of the typical values: hand length (wrist crease to middle
fingertip) ~0.19 m men / ~0.175 m women, breadth ~0.085 m (ANSUR II means); phalanx lengths from radiographic
studies (e.g. Buryanov & Kotiuk 2010; Alexander & Viktor 2010), joint centre to joint centre, plus ~4 mm of
pulp beyond the distal bone; metacarpals with the carpus make the wrist -> MCP distance (~0.09 m).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class HumanHandParams:
    """One simulated person's hand. Lengths [m] at ``scale = 1``; finger tuples are index..little."""

    scale: float = 1.0
    """Uniform size of this person (0.9-1.1 covers most adults); multiplies every length below."""
    mcp: tuple[Vec3, Vec3, Vec3, Vec3] = (
        (0.0, 0.022, 0.089),   # index MCP: ~22 mm radial of the middle one, slightly proximal
        (0.0, 0.0, 0.092),     # middle MCP: defines the operator z axis; wrist -> MCP ~0.09 m
        (0.0, -0.0205, 0.087),  # ring
        (0.0, -0.038, 0.079),  # little: the MCP arc falls off towards the ulnar side
    )
    """Finger MCP joint centres [m]."""
    finger_lengths: tuple[Vec3, Vec3, Vec3, Vec3] = (
        (0.040, 0.023, 0.022),  # index: MCP->PIP, PIP->DIP, DIP->fingertip
        (0.045, 0.027, 0.024),  # middle (hand length 0.092 + 0.096 = 0.188 m)
        (0.042, 0.026, 0.023),  # ring
        (0.033, 0.019, 0.021),  # little
    )
    """Phalanx lengths, joint centre to joint centre; the distal one ends at the fingertip surface [m]."""
    finger_radii: tuple[Vec3, Vec3, Vec3, Vec3] = (
        (0.0095, 0.0085, 0.0078),  # index: half the finger's breadth over each phalanx (~19, 17, 16 mm)
        (0.0095, 0.0087, 0.0080),
        (0.0090, 0.0082, 0.0076),
        (0.0080, 0.0074, 0.0068),
    )
    """Flesh radius around each phalanx [m]."""
    thumb_cmc: Vec3 = (0.012, 0.021, 0.030)
    """Thumb CMC (trapeziometacarpal) joint centre: radial, distal and a little palmar of the wrist [m]."""
    thumb_direction: Vec3 = (0.37, 0.51, 0.78)
    """Direction of the thumb metacarpal at rest (normalised in use): ~40 deg radial of the index metacarpal,
    a little out of the palm plane."""
    thumb_pad_normal: Vec3 = (-0.13, -0.80, 0.58)
    """Where the thumb pad faces at rest (orthogonalised to the bone): towards the index finger, the resting
    thumb being pronated ~90 deg relative to the fingers (its nail faces radially). The direction and the pad
    were fitted so that pulp pinch, tripod and lateral pinch are reached within the joints' mid ranges."""
    thumb_lengths: Vec3 = (0.046, 0.032, 0.028)
    """Metacarpal (CMC->MCP), proximal (MCP->IP), distal (IP->tip) [m]."""
    thumb_radii: Vec3 = (0.013, 0.0105, 0.0095)
    """The metacarpal's radius includes the thenar muscles [m]."""
    palm_width: float = 0.080
    """Palm breadth across the metacarpal heads [m]."""
    palm_thumb_edge: float = 0.033
    """y of the palm's thumb-side (radial) edge [m]."""
    palm_thickness: float = 0.024
    """Palm flesh thickness, dorsal to palmar skin [m]."""
    palm_palmar_offset: float = 0.0
    """x of the palm box centre: its palmar skin is at offset + thickness / 2 [m]."""
    palm_proximal_z: float = 0.008
    palm_distal_z: float = 0.086
    """The palm box spans this z range: from the heel of the hand to just below the MCP line [m]."""
    dip_pip_ratio: float | None = 0.7
    """DIP = ratio * PIP (an equality constraint), as the human flexor tendons couple them; None: independent."""

    def __post_init__(self) -> None:
        if not 0.5 <= self.scale <= 1.5:
            raise ValueError(f"scale must be within 0.5..1.5 (a human hand), got {self.scale}")

    @property
    def hand_length(self) -> float:
        """Wrist to middle fingertip [m], scaled."""
        return self.scale * (self.mcp[1][2] + sum(self.finger_lengths[1]))

    @classmethod
    def from_seed(cls, seed: int) -> HumanHandParams:
        """A plausible random adult: overall size ~N(1, 0.05) (hand length SD is ~5 % of the mean), each
        finger's length and the flesh a few percent off the average."""
        rng = np.random.default_rng(seed)
        base = cls()
        scale = float(np.clip(rng.normal(1.0, 0.05), 0.88, 1.12))
        lengths = tuple(tuple(float(v) for v in np.asarray(f) * np.clip(rng.normal(1.0, 0.025), 0.94, 1.06))
                        for f in base.finger_lengths)
        flesh = float(np.clip(rng.normal(1.0, 0.03), 0.94, 1.06))  # wider flesh would make neighbours touch
        radii = tuple(tuple(float(v) * flesh for v in f) for f in base.finger_radii)
        thumb = tuple(float(v) for v in np.asarray(base.thumb_lengths) * np.clip(rng.normal(1.0, 0.025), 0.94, 1.06))
        return replace(base, scale=scale, finger_lengths=lengths, finger_radii=radii, thumb_lengths=thumb,
                       thumb_radii=tuple(float(v) * flesh for v in base.thumb_radii),
                       palm_thickness=base.palm_thickness * flesh)

"""The real glove's read-out flaws, per taxel and per demonstration: what makes a real glove's touch disagree with
where the hand is, even when the hand is exactly where it seems.

    flaws = GloveFlaws.draw(reader, cfg, rng, settle_s=1.2)     # cfg: `SynthConfig.touch.glove`
    counts = flaws.counts(reader.forces(data), data.time, reader.hand.flexion(data), rng, noise)

Per taxel (drawn once per demonstration):

- **noise**: the glove file's flicker scaled by U(1 - spread, 1 + spread);
- **drift**: the rest level moves linearly at a rate in ±``drift_counts_per_s``;
- **activation**: below a force drawn in [0.5, 1.5] x ``activation_force_n`` the taxel reads nothing (a light
  contact is missed);
- **gain**: the sensitivity differs from the nominal by a log-normal factor (calibration offsets: the layout's one
  threshold per group is wrong for some taxels);
- **settling**: from a time just after the rest (when the hand starts to move) the rest level jumps by
  U(±``settle_offset_counts``), unseen by the calibration on the rest;
- **cross-talk**: a loaded taxel's counts partly appear on its grid neighbours (same part, adjacent row or column);
- **flexion**: a finger's taxels read ``flex_counts_per_rad`` per radian of its flexion, touching or not.

`summary` is what the demonstration's metadata records (``human_touch.glove``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from t2r_toolkit.synth.human.glove import FINGERS
from t2r_toolkit.synth.human.taxels import GloveNoise, GloveReader

if TYPE_CHECKING:
    from t2r_toolkit.synth.config import GloveFlawsConfig


def neighbour_matrix(reader: GloveReader) -> np.ndarray:
    """(num_slots, num_slots) 0/1: slot i reads cross-talk from slot j when both are taxels of the same finger or of
    the palm, one row or one column apart."""
    taxels = reader.hand.taxels
    rows, cols = [], []
    for a in taxels:
        for b in taxels:
            if a.part == b.part and abs(a.row - b.row) + abs(a.col - b.col) == 1:
                rows.append(a.slot - 1)
                cols.append(b.slot - 1)
    out = np.zeros((reader.num_slots, reader.num_slots))
    out[rows, cols] = 1.0
    return out


@dataclass(frozen=True, eq=False)
class GloveFlaws:
    """One glove's flaws in one demonstration; arrays are per slot (``num_slots``; 0 where no pressure taxel)."""

    noise_scale: np.ndarray
    drift: np.ndarray
    """[counts/s]"""
    activation: np.ndarray
    """[N]"""
    gain: np.ndarray
    """Sensitivity factor (counts per newton relative to the glove file's)."""
    settle_offset: np.ndarray
    """[counts] from ``settle_s`` on."""
    settle_s: float
    """[s] simulation time when the glove settles (the hand starts moving)."""
    flex_counts_per_rad: float
    finger: np.ndarray
    """(num_slots,) int: the finger (0..4, thumb..little) a slot sits on, -1 for the palm and empty slots."""
    crosstalk: float
    neighbours: np.ndarray
    """(num_slots, num_slots) 0/1 (`neighbour_matrix`)."""
    pressure: np.ndarray
    """(num_slots,) bool: the pressure taxels (bend sensors and empty slots are left alone)."""

    @classmethod
    def draw(cls, reader: GloveReader, cfg: GloveFlawsConfig, rng: np.random.Generator, *,
             settle_s: float) -> GloveFlaws:
        """This demonstration's flaws; ``settle_s`` [s] is the end of the rest (the settling comes 0-0.3 s later)."""
        n = reader.num_slots
        pressure = np.zeros(n, bool)
        pressure[reader.slot_index] = True
        k = int(pressure.sum())

        def per_taxel(values: np.ndarray, fill: float) -> np.ndarray:
            out = np.full(n, fill)
            out[pressure] = values
            return out

        finger = np.full(n, -1)
        for t in reader.hand.taxels:
            if t.part in FINGERS:
                finger[t.slot - 1] = FINGERS.index(t.part)
        return cls(
            noise_scale=per_taxel(rng.uniform(1 - cfg.noise_spread, 1 + cfg.noise_spread, k), 1.0),
            drift=per_taxel(rng.uniform(-cfg.drift_counts_per_s, cfg.drift_counts_per_s, k), 0.0),
            activation=per_taxel(cfg.activation_force_n * rng.uniform(0.5, 1.5, k), 0.0),
            gain=per_taxel(np.exp(rng.normal(0.0, cfg.gain_spread, k)), 1.0),
            settle_offset=per_taxel(rng.uniform(-cfg.settle_offset_counts, cfg.settle_offset_counts, k), 0.0),
            settle_s=float(settle_s + rng.uniform(0.0, 0.3)),
            flex_counts_per_rad=cfg.flex_counts_per_rad, finger=finger, crosstalk=cfg.crosstalk,
            neighbours=neighbour_matrix(reader), pressure=pressure)

    def counts(self, force: np.ndarray, t: float, flexion: np.ndarray, rng: np.random.Generator,
               noise: GloveNoise, *, newton_per_count: float) -> np.ndarray:
        """``(num_slots,)`` float counts (before rounding) of the pressure taxels for the slot forces ``force`` [N]
        at simulation time ``t`` [s] with the fingers' flexion ``(5,)`` [rad]; other slots 0."""
        f = np.where(np.asarray(force, float) >= self.activation, force, 0.0)
        loaded = self.gain * f / newton_per_count
        loaded = loaded + self.crosstalk * (self.neighbours @ loaded)
        rest = noise.baseline + self.drift * t + np.where(t >= self.settle_s, self.settle_offset, 0.0)
        bend = np.where(self.finger >= 0, np.clip(np.asarray(flexion, float), 0.0, None)[np.maximum(self.finger, 0)],
                        0.0)
        out = rest + loaded + self.flex_counts_per_rad * bend
        if noise.sigma > 0:
            out = out + rng.normal(0.0, noise.sigma, out.shape) * self.noise_scale
        return np.where(self.pressure, out, 0.0)

    def summary(self) -> dict:
        """What the metadata records: the drawn ranges (the full arrays follow from the seed and the config)."""
        p = self.pressure
        return {"taxels": int(p.sum()), "noise_scale": [round(float(self.noise_scale[p].min()), 3),
                                                        round(float(self.noise_scale[p].max()), 3)],
                "drift_counts_per_s": [round(float(self.drift[p].min()), 3), round(float(self.drift[p].max()), 3)],
                "activation_n": [round(float(self.activation[p].min()), 3), round(float(self.activation[p].max()), 3)],
                "gain": [round(float(self.gain[p].min()), 3), round(float(self.gain[p].max()), 3)],
                "settle_s": round(self.settle_s, 3),
                "settle_offset_counts": [round(float(self.settle_offset[p].min()), 3),
                                         round(float(self.settle_offset[p].max()), 3)],
                "crosstalk": self.crosstalk, "flex_counts_per_rad": self.flex_counts_per_rad,
                "neighbour_pairs": int(self.neighbours.sum())}

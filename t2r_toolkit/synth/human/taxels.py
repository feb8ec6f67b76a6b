"""The simulated glove reading: contact forces on the hand's skin -> per-taxel force -> uint8 counts.

Per reading, every active contact that involves a human-hand geom gives its normal force (the same number as
``mj_contactForce``'s first component, read vectorised from ``efc_force``) at its position. The force goes to
the taxels that can feel it, those on the touched body, its parent and its children that lie within
``kernel_cutoff`` of the contact and no deeper than ``kernel_depth`` behind their own skin plane, in proportion
to a Gaussian of the distance (``kernel_sigma``). The weights are normalised per contact, so a contact that some
taxel sees is conserved: the taxel forces sum to its normal force. A self-contact (a fingertip on the palm)
presses both skins and is felt on both. `to_counts` turns forces into the glove's uint8 frame.

    reader = GloveReader(hand)                     # hand: a bound HumanHand
    noise = GloveNoise.sample(reader, rng)         # per-taxel rest offsets of this glove and session
    force = reader.forces(data)                    # (256,) [N] by slot (index = slot - 1)
    frame = reader.read(data, rng, noise)          # (256,) uint8: pressure and bend sensors, others 0
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from t2r_toolkit.synth.human.glove import FINGERS, Glove, load_glove
from t2r_toolkit.synth.human.hand import HumanHand

SIDE_FADE_M = 0.002
"""[m] of skin past a finger's outermost taxel column over which a side contact's reading fades (Gaussian sigma,
about a third of the taxel pitch): 15° past the column on a 7 mm phalanx keeps 70 % of the force, 50° past 2 %."""
PARTS = (*FINGERS, "palm")
"""`GloveReader.part_forces` order: the five fingers, then the palm."""


@dataclass(frozen=True)
class GloveNoise:
    """One glove in one session: per-slot rest offsets and read noise [counts]."""

    baseline: np.ndarray
    """(num_slots,) rest offset of each slot [counts]; 0 where no sensor is."""
    sigma: float
    """Gaussian read noise [counts, 1 sigma]."""
    real: np.ndarray
    """(num_slots,) bool: the slot carries a sensor. Every other slot reads exactly 0."""

    @classmethod
    def sample(cls, reader: GloveReader, rng: np.random.Generator) -> GloveNoise:
        """Offsets drawn uniformly in ``baseline_counts +- baseline_spread_counts`` (clipped at 0)."""
        s = reader.sensing
        base = np.zeros(reader.num_slots)
        real = reader.real
        base[real] = np.clip(rng.uniform(s.baseline_counts - s.baseline_spread_counts,
                                         s.baseline_counts + s.baseline_spread_counts, int(real.sum())), 0.0, None)
        return cls(base, s.noise_counts, real)

    @classmethod
    def none(cls, reader: GloveReader) -> GloveNoise:
        """An ideal glove: no offsets, no noise (counts are the quantised force)."""
        return cls(np.zeros(reader.num_slots), 0.0, reader.real)


def to_counts(force: np.ndarray, rng: np.random.Generator, noise: GloveNoise, *,
              newton_per_count: float) -> np.ndarray:
    """Forces ``(..., num_slots)`` [N] -> uint8 counts: ``baseline + force / newton_per_count + N(0, sigma)``,
    rounded and saturated to 0..255; slots without a sensor are exactly 0. Any value can occur, 0xAA included."""
    f = np.asarray(force, float)
    counts = noise.baseline + f / newton_per_count
    if noise.sigma > 0:
        counts = counts + rng.normal(0.0, noise.sigma, f.shape)
    counts = np.where(noise.real, counts, 0.0)
    return np.clip(np.rint(counts), 0, 255).astype(np.uint8)


class GloveReader:
    """Reads the glove worn by a bound `HumanHand` from a `MjData` of the same model (after ``mj_step``)."""

    def __init__(self, hand: HumanHand, glove: Glove | None = None):
        glove = load_glove() if glove is None else glove
        model = hand.model
        self.hand = hand
        self.sensing = glove.sensing
        self.num_slots = glove.num_slots
        self.slot_index = hand.taxel_slots - 1
        """(N,) 0-based frame index of each taxel site."""
        self.bend_index = np.asarray(hand.bend_slots) - 1
        self.real = np.zeros(self.num_slots, bool)
        self.real[self.slot_index] = True
        self.real[self.bend_index] = True
        self._sites = hand.taxel_site_ids
        self._site_body = hand.taxel_body_ids
        local = model.site_pos[self._sites].copy()  # site positions in their bodies (mirrored for a left hand)
        is_palm = np.array([t.part == "palm" for t in hand.taxels])
        local[:, 2] = 0.0  # a finger taxel's skin normal: radial from the phalanx axis
        local[is_palm] = [1.0, 0.0, 0.0]  # a palm taxel's: the palmar normal
        self._normal_local = local / np.linalg.norm(local, axis=1, keepdims=True)
        # hand body -> which taxels may feel a contact on it: its own, its parent's and its children's
        bodies = list(hand.body_ids)
        self._geom_part = np.full(model.ngeom, -1, np.intp)  # geom -> row of the hand body (-1: not the hand)
        for row, b in enumerate(bodies):
            self._geom_part[model.geom_bodyid == b] = row
        self._mask = np.zeros((len(bodies), len(self._sites)), bool)
        for row, b in enumerate(bodies):
            near = {b, int(model.body_parentid[b])} | {c for c in bodies if model.body_parentid[c] == b}
            self._mask[row] = np.isin(self._site_body, list(near))
        part_of = {"palm": 5, **{f"thumb_{s}": 0 for s in ("metacarpal", "proximal", "distal")}}
        part_of.update({f"{f}_{s}": k + 1 for k, f in enumerate(FINGERS[1:]) for s in ("proximal", "middle", "distal")})
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)[len(hand.prefix):] for b in bodies]
        self._body_part = np.array([part_of[n] for n in names], np.intp)  # hand body row -> PARTS index
        self._distal_rows = np.array([names.index(f"{f}_distal") for f in FINGERS], np.intp)
        self._body_ids = np.asarray(bodies, np.intp)
        self._elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        self._columns = np.deg2rad([glove.thumb_rows.column_angle_deg] + [glove.finger_rows.column_angle_deg] * 4)
        self.side_roll = np.zeros(len(FINGERS))
        """(5,) [rad] per finger, thumb..little: how far round the phalanx from its pad the person's contacts sit
        (0: on the pad). Set by the synthetic demonstrator's touch behaviour (`side_contacts`)."""

    # -- contacts -----------------------------------------------------------------------------------
    def contacts(self, data: mujoco.MjData, *, objects_only: bool = False):
        """The hand's active contacts, one entry per touched hand body: ``(pos (E, 3) [m], normal force (E,) [N],
        hand body row (E,), other geom (E,))``. ``objects_only`` drops self-contacts."""
        n = data.ncon
        empty = (np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.intp), np.zeros(0, np.intp))
        if n == 0:
            return empty
        con = data.contact
        geom = con.geom
        adr = con.efc_address
        part = self._geom_part[geom]  # (n, 2)
        active = (adr >= 0) & (part >= 0).any(axis=1)
        if objects_only:
            active &= (part < 0).any(axis=1)
        if not active.any():
            return empty
        idx = np.flatnonzero(active)
        force = self._normal_force(data, adr[idx], con.dim[idx])
        pos = con.pos[idx]
        side = part[idx]
        pos2, f2, row, other = [], [], [], []
        for k in (0, 1):
            on = side[:, k] >= 0
            pos2.append(pos[on])
            f2.append(force[on])
            row.append(side[on, k])
            other.append(geom[idx[on], 1 - k])
        return np.concatenate(pos2), np.concatenate(f2), np.concatenate(row), np.concatenate(other)

    def _normal_force(self, data: mujoco.MjData, adr: np.ndarray, dim: np.ndarray) -> np.ndarray:
        """Contact normal force [N], as ``mj_contactForce(...)[0]``: elliptic cones keep it in the first
        constraint row; a pyramid's normal force is the sum of its 2 (dim - 1) edge forces."""
        efc = data.efc_force
        if self._elliptic:
            return np.maximum(efc[adr], 0.0)
        rows = np.where(dim > 1, 2 * (dim - 1), 1)
        out = np.zeros(len(adr))
        for k in range(int(rows.max())):
            use = k < rows
            out[use] += efc[adr[use] + k]
        return np.maximum(out, 0.0)

    # -- readings -----------------------------------------------------------------------------------
    def side_contacts(self, pos: np.ndarray, force: np.ndarray, row: np.ndarray, data: mujoco.MjData
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Contacts as a person touching with the side of a finger feels them: on each finger with a `side_roll`,
        the contact point turned about its phalanx's axis by that angle, and its force faded beyond the outermost
        taxel column (a Gaussian of the arc length past it, `SIDE_FADE_M`): far round the side, no taxel is under
        the skin that touches. (pos (E, 3) [m], force (E,) [N]) -> the same, changed."""
        part = self._body_part[row]
        rolled = (part < len(FINGERS)) & (self.side_roll[np.minimum(part, len(FINGERS) - 1)] != 0.0)
        if not rolled.any():
            return pos, force
        pos, force = pos.copy(), force.copy()
        for e in np.flatnonzero(rolled):
            b = self._body_ids[row[e]]
            origin, R = data.xpos[b], data.xmat[b].reshape(3, 3)
            local = R.T @ (pos[e] - origin)
            a = self.side_roll[part[e]]
            c, s_ = np.cos(a), np.sin(a)
            x, y = c * local[0] - s_ * local[1], s_ * local[0] + c * local[1]
            local = np.array([x, y, local[2]])
            beyond = max(0.0, abs(np.arctan2(y, x)) - self._columns[part[e]]) * np.hypot(x, y)  # [m] of arc
            force[e] *= np.exp(-0.5 * (beyond / SIDE_FADE_M) ** 2)
            pos[e] = origin + R @ local
        return pos, force

    def taxel_forces(self, data: mujoco.MjData) -> np.ndarray:
        """(N,) [N] force felt by each taxel site, in ``hand.taxels`` order."""
        out = np.zeros(len(self._sites))
        pos, force, row, _ = self.contacts(data)
        if len(force) == 0:
            return out
        pos, force = self.side_contacts(pos, force, row, data)
        s = self.sensing
        sites = data.site_xpos[self._sites]  # (N, 3)
        R = data.xmat[self._site_body].reshape(-1, 3, 3)
        normal = (R @ self._normal_local[:, :, None])[:, :, 0]  # (N, 3) world skin normals
        d2 = (pos * pos).sum(1)[:, None] - 2.0 * pos @ sites.T + (sites * sites).sum(1)[None]  # (E, N) [m^2]
        depth = pos @ normal.T - (sites * normal).sum(1)[None]  # (E, N) [m], > 0: outside the skin plane
        w = np.exp(-0.5 * d2 / s.kernel_sigma**2)
        w *= (d2 < s.kernel_cutoff**2) & (depth > -s.kernel_depth) & self._mask[row]
        total = w.sum(axis=1)
        seen = total > 0
        if seen.any():
            out = (w[seen] * (force[seen] / total[seen])[:, None]).sum(axis=0)
        return out

    def forces(self, data: mujoco.MjData) -> np.ndarray:
        """(num_slots,) [N] the taxel forces by slot (frame index = slot - 1); bend and empty slots 0."""
        out = np.zeros(self.num_slots)
        out[self.slot_index] = self.taxel_forces(data)
        return out

    def body_forces(self, data: mujoco.MjData, *, objects_only: bool = True) -> np.ndarray:
        """(16,) [N] summed contact normal force on each hand body (``hand.body_ids`` order); by default only
        contacts with things other than the hand."""
        _, force, row, _ = self.contacts(data, objects_only=objects_only)
        return np.bincount(row, weights=force, minlength=len(self._body_part))

    def part_forces(self, data: mujoco.MjData, *, objects_only: bool = True) -> np.ndarray:
        """(6,) [N] summed contact normal force on each finger (all its segments) and on the palm, `PARTS` order."""
        f = self.body_forces(data, objects_only=objects_only)
        return np.bincount(self._body_part, weights=f, minlength=len(PARTS))

    def tip_forces(self, data: mujoco.MjData, *, objects_only: bool = True) -> np.ndarray:
        """(5,) [N] contact normal force on each finger's distal phalanx, thumb..little: when a closing
        finger should stop (a wrapping finger touches with its proximal phalanx first and keeps curling)."""
        return self.body_forces(data, objects_only=objects_only)[self._distal_rows]

    def bend(self, data: mujoco.MjData) -> np.ndarray:
        """(5,) noiseless bend-sensor readings [counts, float], thumb..little."""
        s = self.sensing
        return s.bend_rest_counts + s.bend_counts_per_rad * np.clip(self.hand.flexion(data), 0.0, None)

    def read(self, data: mujoco.MjData, rng: np.random.Generator, noise: GloveNoise, *, flaws=None) -> np.ndarray:
        """One glove frame ``(num_slots,)`` uint8: pressure taxels from the contacts, bend sensors from the
        finger flexion, every other slot 0. ``flaws`` (a `t2r_toolkit.synth.human.flaws.GloveFlaws`): the
        pressure taxels read with a real glove's flaws."""
        if flaws is None:
            frame = to_counts(self.forces(data), rng, noise, newton_per_count=self.sensing.newton_per_count)
        else:
            counts = flaws.counts(self.forces(data), float(data.time), self.hand.flexion(data), rng, noise,
                                  newton_per_count=self.sensing.newton_per_count)
            frame = np.clip(np.rint(counts), 0, 255).astype(np.uint8)
        bend = self.bend(data)
        if self.sensing.bend_noise_counts > 0:
            bend = bend + rng.normal(0.0, self.sensing.bend_noise_counts, bend.shape)
        frame[self.bend_index] = np.clip(np.rint(bend), 0, 255).astype(np.uint8)
        return frame

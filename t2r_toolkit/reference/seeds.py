"""Cold-start seeds of the kinematic reference: a table of random joint samples per finger and where they put the
finger's keypoint frames, looked up by nearest neighbour.

A cold start (the first frame, after a reset) used to solve from several seeds (100 iterations each) and keep each
finger's best: 35-115 ms on LEAP. Each finger's keypoints depend on its own joints only, so one table of
``SAMPLES`` random hand configurations gives every finger ``SAMPLES`` candidate poses at once: the seed is, finger
by finger, the sample whose keypoint frames (in the base body's frame, weighted as in the IK) lie closest to the
targets, or the current pose when that is closer; a finger whose sample is in the palm takes its next-nearest one,
fingers in each other are moved back towards their current poses. A few iterations refine the seed.

    seeds = SeedTable(model, q_rest, qpos_adr, lower, upper, frames, fingers, base_body, weights, couplings)
    qpos = seeds.seed(data.qpos, targets_world, T_world_base, keypoints_world, penetrating)
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import mujoco
import numpy as np

from t2r_toolkit.hands.mimic import Couplings

SAMPLES = 4096
"""Samples in the table (8 values per joint of a 4-joint finger)."""
LIMIT_SHARE = 0.1
"""Share of a joint's samples put on each of its limits: out-of-reach targets have their best compromise on a face
or corner of the joint box (LEAP's thumb), which interior samples miss."""
BACK_OFF = (0.5, 0.25, 0.0)
"""Shares of the way from their current poses to their samples that two fingers in each other are moved back to,
in turn."""
CANDIDATES = 8
"""Nearest samples a finger in an object or fixture tries, in turn."""
PALM_PENETRATION_M = 5e-4
"""[m] a sample whose finger is this deep in the palm is left out of the lookups."""
ROUNDS = 8
"""Penetration checks of a seed (each ~50 us on LEAP)."""


class SeedTable:
    """Per finger: ``SAMPLES`` joint samples (within the limits, mimic joints coupled) and the keypoint frames they
    give, in the base body's frame. ``fingers``: per finger (qpos addresses of its hand joints, its keypoint rows,
    its collision geoms). Built once per IK model and process (~10 ms on LEAP)."""

    def __init__(self, model: mujoco.MjModel, q_rest: np.ndarray, qpos_adr: np.ndarray, lower: np.ndarray,
                 upper: np.ndarray, frames: list[tuple[str, int]],
                 fingers: list[tuple[np.ndarray, np.ndarray, tuple[int, ...]]], base_body: int, weights: np.ndarray,
                 couplings: Couplings | None, *, palm: tuple[int, ...] = (), samples: int = SAMPLES, seed: int = 0):
        self.fingers = fingers
        self._finger_of_geom = np.full(model.ngeom, -1)
        """geom -> index of its finger (-1: the palm, an object, or no finger with keypoints)."""
        for f, (_, _, geoms) in enumerate(fingers):
            self._finger_of_geom[list(geoms)] = f
        key = _fingerprint(model, q_rest, qpos_adr, lower, upper, frames, [adr for adr, _, _ in fingers], base_body,
                           couplings, samples, seed, palm, model.geom_contype, model.geom_conaffinity, model.geom_margin)
        if key not in _TABLES:
            if len(_TABLES) >= CACHED:
                _TABLES.pop(next(iter(_TABLES)))
            qpos, points = _table(model, q_rest, qpos_adr, lower, upper, frames, fingers, base_body, couplings,
                                  samples, seed)
            _TABLES[key] = qpos, points, _in_palm(model, qpos, fingers, palm)
        qpos, points, in_palm = _TABLES[key]
        self._in_palm = in_palm
        """(fingers, N) bool: the finger of sample n penetrates the palm (such samples are never seeds)."""
        w2 = np.asarray(weights, float) ** 2
        self._q = [qpos[:, adr] for adr, _, _ in fingers]
        # the weighted squared distance to goals g, sum_r w_r^2 |p_r - g_r|^2 = |p|_w^2 - 2 (w^2 p) . g + |g|_w^2,
        # as one matrix-vector product per finger
        self._w2 = [np.repeat(w2[rows], 3) for _, rows, _ in fingers]
        self._pw = [points[:, rows].reshape(samples, -1) * w for (_, rows, _), w in zip(fingers, self._w2)]
        self._p2 = [np.einsum("nk,nk->n", pw, points[:, rows].reshape(samples, -1))
                    for (_, rows, _), pw in zip(fingers, self._pw)]

    def nearest(self, targets: np.ndarray, T_world_base: np.ndarray, k: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per finger: the joints (k, j) of the ``k`` table samples nearest the ``targets`` (n, 3) [m], world) and
        their weighted RMS distances (k,) [m], nearest first."""
        R, t = T_world_base[:3, :3], T_world_base[:3, 3]
        goal = (targets - t) @ R
        out = []
        for (_, rows, _), q, pw, p2, w2, bad in zip(self.fingers, self._q, self._pw, self._p2, self._w2,
                                                     self._in_palm):
            g = goal[rows].reshape(-1)
            cost = p2 - 2.0 * (pw @ g) + float(w2 @ (g * g))
            cost[bad] = np.inf
            if k == 1:
                best = np.array([np.argmin(cost)])
            else:
                best = np.argpartition(cost, k - 1)[:k] if k < len(cost) else np.arange(len(cost))
                best = best[np.argsort(cost[best])]
            out.append((q[best], np.sqrt(np.maximum(cost[best], 0.0) / (w2.sum() / 3))))
        return out

    def seed(self, qpos: np.ndarray, targets: np.ndarray, T_world_base: np.ndarray, current: np.ndarray,
             penetrating: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """A copy of ``qpos`` with each finger's joints from the table sample nearest the ``targets`` (n, 3) [m],
        world) where that is nearer than the finger's ``current`` keypoint frames (n, 3) [m]. ``penetrating(qpos)``:
        the geom pairs (m, 2) that penetrate at ``qpos``. A finger in the palm (or an object, a fixture) takes its
        next-nearest sample (up to ``CANDIDATES``), then its current pose; two fingers in each other are moved back
        towards their current poses (``BACK_OFF``)."""
        R, t = T_world_base[:3, :3], T_world_base[:3, 3]
        goal, now = (targets - t) @ R, (current - t) @ R
        start = [qpos[adr] for adr, _, _ in self.fingers]
        options: list[list[np.ndarray]] = []  # per finger: the samples to try, nearest first, then where it is
        for (_, rows, _), (q, dist), w2, q0 in zip(self.fingers, self.nearest(targets, T_world_base, CANDIDATES),
                                                   self._w2, start):
            d = now[rows].reshape(-1) - goal[rows].reshape(-1)
            stay = float(w2 @ (d * d)) / (w2.sum() / 3)
            options.append([*q[dist ** 2 < stay], q0])
        choice = np.zeros(len(self.fingers), int)
        share = np.ones(len(self.fingers))

        def build() -> np.ndarray:
            out = qpos.copy()
            for (adr, _, _), q0, opts, c, a in zip(self.fingers, start, options, choice, share):
                out[adr] = q0 + a * (opts[c] - q0)
            return out

        out = build()
        if penetrating is None:
            return out
        backs = iter(BACK_OFF)
        for _ in range(ROUNDS):
            pairs = penetrating(out)
            if not len(pairs):
                break
            owners = self._finger_of_geom[np.asarray(pairs, int)]
            alone = {int(max(a, b)) for a, b in owners if min(a, b) < 0 <= max(a, b)}  # into the palm or the scene
            for f in alone:
                choice[f] = min(choice[f] + 1, len(options[f]) - 1)
            crossed = {int(f) for a, b in owners if min(a, b) >= 0 for f in (a, b)} - alone
            if crossed:
                back = next(backs, 0.0)
                for f in crossed:
                    share[f] = min(share[f], back)
            elif not alone:
                break
            out = build()
        return out


def low_discrepancy(n: int, dims: int, shift: np.ndarray) -> np.ndarray:
    """(n, dims) points in [0, 1) of the R_d sequence (Roberts 2018: additive recurrence by the powers of the
    generalised golden ratio), shifted by ``shift`` (dims,): covers the unit box more evenly than random points."""
    phi = 2.0
    for _ in range(30):  # the positive root of x^(d+1) = x + 1
        phi = (1.0 + phi) ** (1.0 / (dims + 1))
    alpha = phi ** -np.arange(1, dims + 1)
    return (shift + np.arange(1, n + 1)[:, None] * alpha) % 1.0


_TABLES: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
"""Tables by model fingerprint: a process builds one per hand model, however many references it makes."""
CACHED = 16


def _fingerprint(model: mujoco.MjModel, *parts) -> bytes:
    """A digest of what a table depends on: the model's kinematic tree and the table's arguments."""
    h = hashlib.blake2b(digest_size=16)
    for a in (model.body_parentid, model.body_pos, model.body_quat, model.body_jntadr, model.body_jntnum,
              model.jnt_type, model.jnt_axis, model.jnt_pos, model.jnt_qposadr, model.qpos0, model.site_pos,
              model.site_bodyid):
        h.update(np.ascontiguousarray(a).tobytes())
    for part in parts:
        if isinstance(part, Couplings):
            part = (part.mimic_qpos, part.leader_qpos, part.multiplier, part.offset)
        h.update(repr(part).encode() if not isinstance(part, np.ndarray) else part.tobytes())
    return h.digest()


def _table(model: mujoco.MjModel, q_rest: np.ndarray, qpos_adr: np.ndarray, lower: np.ndarray, upper: np.ndarray,
           frames: list[tuple[str, int]], fingers: list, base_body: int, couplings: Couplings | None, samples: int,
           seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(qpos (N, nq), keypoint frames (N, n, 3) [m] in the base body's frame) of the table's samples."""
    qpos = np.repeat(np.asarray(q_rest, float)[None], samples, axis=0)
    # each finger's joints from its own low-discrepancy (R_d) sequence: an even cover of its joint box (fingers are
    # independent, so one row of the table holds one sample of every finger)
    column = {int(a): k for k, a in enumerate(qpos_adr)}
    rng = np.random.default_rng(seed)
    for adr, _, _ in fingers:
        cols = [column[int(a)] for a in adr]
        u = low_discrepancy(samples, len(adr), rng.random(len(adr)))
        u = np.clip((u - LIMIT_SHARE) / (1.0 - 2.0 * LIMIT_SHARE), 0.0, 1.0)  # some samples on the joint limits
        qpos[:, adr] = lower[cols] + u * (upper[cols] - lower[cols])
    if couplings is not None:
        qpos[:, couplings.mimic_qpos] = couplings.offset + couplings.multiplier * qpos[:, couplings.leader_qpos]
    frame_body = [int(model.site_bodyid[i]) if kind == "site" else i for kind, i in frames]
    xpos, xmat = forward_kinematics(model, qpos, [*frame_body, base_body])
    points = np.array([xpos[b] + (_times(xmat[b], model.site_pos[i]) if kind == "site" else 0.0)
                       for (kind, i), b in zip(frames, frame_body)]).transpose(1, 0, 2)  # (N, frames, 3)
    points = np.einsum("nrk,nkj->nrj", points - xpos[base_body][:, None], xmat[base_body])  # into the base frame
    return qpos, points


def _in_palm(model: mujoco.MjModel, qpos: np.ndarray, fingers: list, palm: tuple[int, ...]) -> np.ndarray:
    """(fingers, N) bool: finger f of sample n penetrates the palm deeper than ``PALM_PENETRATION_M`` (one
    ``mj_collision`` a sample: a finger's contacts with the palm depend on its own joints only)."""
    out = np.zeros((len(fingers), len(qpos)), bool)
    is_palm = np.zeros(model.ngeom, bool)
    is_palm[list(palm)] = True
    finger_of = np.full(model.ngeom, -1)
    for f, (_, _, geoms) in enumerate(fingers):
        finger_of[list(geoms)] = f
    if not is_palm.any() or not (model.geom_contype[is_palm].any() or model.geom_conaffinity[is_palm].any()):
        return out  # no palm pairs are avoided
    data = mujoco.MjData(model)
    data.mocap_pos[:] = 1e3  # objects and fixtures out of the way
    for k in range(len(qpos)):
        data.qpos[:] = qpos[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        if not data.ncon:
            continue
        geom, dist = data.contact.geom, data.contact.dist
        deep = dist < -PALM_PENETRATION_M
        a, b = geom[deep, 0], geom[deep, 1]
        f = np.where(is_palm[a], finger_of[b], np.where(is_palm[b], finger_of[a], -1))
        out[f[f >= 0], k] = True
    return out


def forward_kinematics(model: mujoco.MjModel, qpos: np.ndarray, bodies: list[int]
                       ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """World positions (N, 3) and rotation matrices (N, 3, 3) of ``bodies`` (and their ancestors) for N
    configurations ``qpos`` (N, nq) at once: ``mj_kinematics`` in NumPy, for trees of hinge and slide joints (a
    table of thousands of samples in milliseconds instead of a call per sample). Mocap bodies are not handled."""
    n = len(qpos)
    chain: set[int] = set()
    for b in bodies:
        while b > 0 and b not in chain:
            chain.add(b)
            b = int(model.body_parentid[b])
    xpos = {0: np.zeros((n, 3))}
    xmat = {0: np.broadcast_to(np.eye(3), (n, 3, 3))}
    for b in sorted(chain):  # parents come before their children in MuJoCo's body order
        parent = int(model.body_parentid[b])
        R0 = np.empty(9)
        mujoco.mju_quat2Mat(R0, model.body_quat[b])
        R = _times(xmat[parent], R0.reshape(3, 3))
        p = xpos[parent] + _times(xmat[parent], model.body_pos[b])
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            kind, axis, adr = int(model.jnt_type[j]), model.jnt_axis[j], int(model.jnt_qposadr[j])
            value = qpos[:, adr] - model.qpos0[adr]
            if kind == mujoco.mjtJoint.mjJNT_HINGE:  # rotate about the axis through the joint's anchor (Rodrigues)
                anchor = p + _times(R, model.jnt_pos[j])
                K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
                s, c = np.sin(value)[:, None, None], np.cos(value)[:, None, None]
                R = R + s * _times(R, K) + (1 - c) * _times(R, K @ K)
                p = anchor - _times(R, model.jnt_pos[j])
            elif kind == mujoco.mjtJoint.mjJNT_SLIDE:
                p = p + _times(R, axis) * value[:, None]
            else:
                raise ValueError(f"forward_kinematics handles hinge and slide joints, body {b} has joint type {kind}")
        xpos[b], xmat[b] = p, R
    return xpos, xmat


def _times(R: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``R @ B`` for a stack of rotations R (N, 3, 3) and one matrix (3, k) or vector (3,), as one BLAS product
    (NumPy's batched matmul of 3x3 matrices loops in C, ~1 us a sample)."""
    out = R.reshape(-1, 3) @ B
    return out.reshape(len(R), 3, *B.shape[1:])

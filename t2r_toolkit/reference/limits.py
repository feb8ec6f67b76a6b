"""The kinematic reference's own mink pieces: one fused keypoint task, and velocity-damper collision limits."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

# -- mink pieces --------------------------------------------------------------------------------------
_FRICTIONLESS = int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS)
"""As a plain int: comparing an array with the enum converts element by element (~30 us a call)."""
UNBOUNDED_BELOW = np.full(256, -1e30)
"""Lower bounds of the collision rows (one-sided), sliced instead of allocated per QP."""


class KeypointTask(mink.Task):
    """Position targets for n frames in one task (k = 3n): the same QP terms as n mink `FrameTask`s with
    ``orientation_cost=0`` and these position costs (the error is taken in the world frame instead of each
    frame's own, which the isotropic cost makes equivalent), assembled in one pass."""

    def __init__(self, model: mujoco.MjModel, frames: list[tuple[str, int]], costs: np.ndarray, lm_damping: float = 0.0):
        self.k = 3 * len(frames)
        super().__init__(cost=np.repeat(np.asarray(costs, float), 3), gain=1.0, lm_damping=lm_damping)
        self.model = model
        self.frames = list(frames)
        self._sites = np.array([i for kind, i in frames if kind == "site"], int)
        self._bodies = np.array([i for kind, i in frames if kind == "body"], int)
        self._site_rows = np.array([r for r, (kind, _) in enumerate(frames) if kind == "site"], int)
        self._body_rows = np.array([r for r, (kind, _) in enumerate(frames) if kind == "body"], int)
        self.targets = np.zeros((len(frames), 3))
        self._jac = np.zeros((self.k, model.nv))
        self._jac_rows = [(mujoco.mj_jacSite if kind == "site" else mujoco.mj_jacBody, self._jac[3 * r:3 * r + 3], i)
                          for r, (kind, i) in enumerate(frames)]
        """(MuJoCo Jacobian function, the rows of the Jacobian it fills, site or body id) per frame."""
        self._cost_column = self.cost[:, None]

    def set_targets(self, targets: np.ndarray) -> None:
        """World positions (n, 3) [m] for the frames, in task order."""
        self.targets = np.array(targets, float).reshape(-1, 3)

    def positions(self, data: mujoco.MjData) -> np.ndarray:
        out = np.empty((len(self.frames), 3))
        out[self._site_rows] = data.site_xpos[self._sites]
        out[self._body_rows] = data.xpos[self._bodies]
        return out

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return (self.positions(configuration.data) - self.targets).reshape(-1)

    def compute_qp_residual(self, configuration: mink.Configuration) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's weighted residual (``Task._weighted_residual`` with gain 1), error and Jacobian in one pass."""
        weighted_error, mu = self.compute_qp_error(configuration)
        return self.weighted_jacobian(configuration), weighted_error, mu

    def compute_qp_error(self, configuration: mink.Configuration) -> tuple[np.ndarray, float]:
        """The weighted error and LM term of `compute_qp_residual` alone (a trial step needs only its cost)."""
        self.last_error = (self.positions(configuration.data) - self.targets).reshape(-1)
        weighted_error = -self.cost * self.last_error
        return weighted_error, self.lm_damping * float(weighted_error @ weighted_error)

    def weighted_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return self._cost_column * self.compute_jacobian(configuration)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        model, data = self.model, configuration.data
        for jacobian, rows, i in self._jac_rows:
            jacobian(model, data, rows, None, i)
        return self._jac


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (m, 3) arrays (np.cross costs ~20 us of overhead per call)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


class ContactAvoidanceLimit(mink.Limit):
    """mink's collision-avoidance velocity damper (``CollisionAvoidanceLimit``) with MuJoCo's own collision pipeline
    as the distance query: one ``mj_collision`` over geoms whose contact bits select the pairs (different fingers,
    finger and palm, hand and object) and whose margins are half the detection distance, instead of one
    ``mj_geomDistance`` per listed pair. The contacts are frictionless (condim 1), so ``mj_makeConstraint`` writes
    each one's d(dist)/dq as a dense constraint row in C; `rows` computes the same from ``cdof`` (for sparse
    models, and as its check). One row per contact (a box pair may give several):
    ``-dd/dq · dq <= gain · (dist - min_dist)`` while apart, ``<= 0`` (no closer) inside ``min_dist``, and a push
    back to contact when penetrating; a pair with a ``push`` geom inside ``min_dist`` is pushed back out to it (an
    object that moves between frames by its tracked pose may bring it there). Pairs that touch in the rest pose are
    ignored, and the pairs `set_passing` lets through."""

    def __init__(self, model: mujoco.MjModel, *, gain: float, detection: float, min_distance: np.ndarray,
                 ignore: set[tuple[int, int]] = frozenset(), push: np.ndarray | None = None):
        self.model = model
        self.gain = gain
        self.detection = detection
        self.min_distance = np.asarray(min_distance, float)
        """(ngeom,) [m]: a pair keeps the larger of its two geoms' values."""
        self.push = np.zeros(model.ngeom, bool) if push is None else np.asarray(push, bool)
        """(ngeom,): a pair with one of these geoms is pushed out to its minimum distance, not only out of contact."""
        self._any_push = bool(self.push.any())
        self._ignored = np.zeros((model.ngeom, model.ngeom), bool)
        """ignored[a, b]: the pair is ignored (both orders; a table lookup, np.isin costs ~20 us a call)."""
        for a, b in ignore:
            self._ignored[a, b] = self._ignored[b, a] = True
        self._rest_ignored = self._ignored.copy()
        self.version = 0
        """Counts the changes of the pairs let through (rows found before a change are stale)."""
        self._filtering = bool(len(ignore))
        self._none = (np.zeros((0, 2), int), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
        self._no_rows = (np.zeros((0, model.nv)), np.zeros(0), np.zeros(0))
        self._dmin = float(self.min_distance[0]) if np.all(self.min_distance == self.min_distance[0]) else None
        self._native = bool(np.all(model.geom_condim[model.geom_contype > 0] == 1)) and not mujoco.mj_isSparse(model)
        """Rows from mj_makeConstraint (the IK model's contacts are frictionless and its Jacobians dense)."""
        # chain[b, v]: dof v moves body b (the dofs of b and its ancestors)
        self._chain = np.zeros((model.nbody, model.nv), bool)
        for b in range(1, model.nbody):
            a = b
            while a > 0:
                start, num = model.body_dofadr[a], model.body_dofnum[a]
                if num:
                    self._chain[b, start:start + num] = True
                a = model.body_parentid[a]

    def set_passing(self, geoms_a: np.ndarray, geoms_b: np.ndarray, passing: bool) -> None:
        """Let the pairs between ``geoms_a`` and ``geoms_b`` through (no rows) or avoid them again (pairs that touch
        in the rest pose stay ignored)."""
        a, b = np.ix_(np.asarray(geoms_a, int), np.asarray(geoms_b, int))
        ignored = passing | self._rest_ignored[a, b]
        if np.array_equal(self._ignored[a, b], ignored):
            return
        self._ignored[a, b] = ignored
        self._ignored[b.T, a.T] = self._ignored[a, b].T
        self._filtering = bool(self._ignored.any())
        self.version += 1

    def contacts(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The selected contacts within the detection distance: geom ids (m, 2), dist (m,), midpoints (m, 3),
        normals (m, 3) (from the first geom to the second). A box pair may give several (one per corner/edge)."""
        mujoco.mj_collision(self.model, data)
        if data.ncon == 0:
            return self._none
        con = data.contact
        geom, dist, pos, normal = con.geom, con.dist, con.pos, con.frame[:, :3]
        if self._filtering:
            keep = ~self._ignored[geom[:, 0], geom[:, 1]]
            geom, dist, pos, normal = geom[keep], dist[keep], pos[keep], normal[keep]
        return geom, dist, pos, normal

    def rows(self, data: mujoco.MjData, geoms: np.ndarray, dist: np.ndarray, mid: np.ndarray,
             normal: np.ndarray) -> np.ndarray:
        """(m, nv): d(dist)/dq of each contact (the normal component of the relative velocity of its two points)."""
        model = self.model
        m = len(dist)
        bodies = model.geom_bodyid[geoms.T.reshape(-1)]  # first geoms, then second geoms
        half = 0.5 * dist[:, None] * normal
        points = np.concatenate([mid - half, mid + half])
        normals = np.concatenate([normal, normal])
        off = points - data.subtree_com[model.body_rootid[bodies]]
        cdof = data.cdof
        r = normals @ cdof[:, 3:].T + _cross(off, normals) @ cdof[:, :3].T
        r *= self._chain[bodies]
        return r[m:] - r[:m]

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.limits.Constraint:
        G, h, _ = self.rows_now(configuration.data, dt)
        return mink.limits.Constraint(G=G, h=h) if len(h) else mink.limits.Constraint()

    def rows_now(self, data: mujoco.MjData, dt: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The limit's rows at the current kinematics (``mj_kinematics`` and ``mj_comPos`` done): G (m, nv), h (m,)
        of ``G dq <= h``, and each contact's distance (m,) [m] (m = 0 when no pair is near)."""
        model = self.model
        if self._native:
            # condim-1 contacts: mj_makeConstraint writes exactly these rows (d(dist)/dq) as dense efc_J, in C
            mujoco.mj_collision(model, data)
            mujoco.mj_makeConstraint(model, data)
            nefc = data.nefc
            if nefc == data.ncon:  # the usual case: one row per contact, in contact order, nothing else
                geoms, dist = data.contact.geom, data.efc_pos[:nefc].copy()  # kept past the next query
                J = data.efc_J[:nefc * model.nv].reshape(nefc, model.nv)
            else:
                sel = np.nonzero(data.efc_type[:nefc] == _FRICTIONLESS)[0]
                geoms = data.contact.geom[data.efc_id[sel]] if len(sel) else self._none[0]
                dist = data.efc_pos[sel]
                J = data.efc_J.reshape(nefc, model.nv)[sel] if len(sel) else np.zeros((0, model.nv))
            if self._filtering and len(dist):
                keep = ~self._ignored[geoms[:, 0], geoms[:, 1]]
                geoms, dist, J = geoms[keep], dist[keep], J[keep]
        else:
            geoms, dist, mid, normal = self.contacts(data)
            J = self.rows(data, geoms, dist, mid, normal) if len(dist) else None
        if not len(dist):
            return self._no_rows
        G = -J
        dmin = self._dmin if self._dmin is not None else \
            np.maximum(self.min_distance[geoms[:, 0]], self.min_distance[geoms[:, 1]])
        # gain (dist - dmin) while apart, 0 inside dmin, gain dist when penetrating (dmin >= 0); a pair with a push
        # geom inside dmin: gain (dist - dmin), back out to it
        h = self.gain * (np.maximum(dist - dmin, 0.0) + np.minimum(dist, 0.0))
        if self._any_push:
            pushed = (self.push[geoms[:, 0]] | self.push[geoms[:, 1]]) & (dist <= dmin)
            if pushed.any():
                h = np.where(pushed, self.gain * (dist - dmin), h)
        if dt != 1.0:
            h = h / dt
        return G, h, dist

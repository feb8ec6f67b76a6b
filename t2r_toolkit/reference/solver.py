"""The kinematic reference's solver: damped (Levenberg-Marquardt) steps of the IK's QP, solved with daqp.

One iteration at the current configuration: min 1/2 dq'H dq + c'dq subject to the joint-limit bounds
``lo <= dq <= hi`` and the collision rows ``G dq <= h`` (soft: relaxed to "no deeper" when they and the limits
disagree). H and c stack the weighted task residuals as ``mink.build_ik`` does. `KinematicReference` owns the
state this mixin reads (configuration, tasks, collision limit, damping, posture weights).
"""

from __future__ import annotations

import itertools
import logging

import daqp
import mink
import mujoco
import numpy as np

from t2r_toolkit.reference.limits import UNBOUNDED_BELOW, KeypointTask

log = logging.getLogger(__name__)

REDETECT_STEP = 0.08
"""[rad] after the joints moved this far within a frame the collision rows are found anew, not re-linearised."""
LM_DAMPING_MAX = 10.0
"""Ceiling of the adaptive Levenberg-Marquardt damping (the task costs are in hand lengths and radians)."""
COLD_PENETRATION_M = 5e-4
"""A cold-start solution penetrating deeper than this [m] is not used when a collision-free seed exists."""


class LevenbergMarquardt:
    """The IK iterations of `KinematicReference` (see the module docstring)."""

    def _residual(self, jacobian: bool = True) -> tuple[np.ndarray | None, np.ndarray, float, float, np.ndarray | None]:
        """Stacked weighted task Jacobians W and errors e (mink's), their LM term, the objective, and the keypoint
        errors (n, 3) [m], at the current configuration. With one fused keypoint task and ``jacobian=False``, W is
        None (`_with_jacobian` adds it while the configuration has not moved): a trial step needs only its cost,
        and the Jacobian is the larger part of a residual."""
        conf = self.configuration
        self._aim_frame_tasks()
        if len(self.tasks) == 1 and not jacobian and isinstance(self.tasks[0], KeypointTask):
            e, mu = self.tasks[0].compute_qp_error(conf)
            W = None
        elif len(self.tasks) == 1:
            W, e, mu = self.tasks[0].compute_qp_residual(conf)
        else:
            Ws, es, mu = [], [], 0.0
            for task in self.tasks:
                Wt, et, m = task.compute_qp_residual(conf)
                Ws.append(Wt)
                es.append(et)
                mu += m
            W, e = np.vstack(Ws), np.concatenate(es)
        cost = float(e @ e)
        if self._posture_w2 is not None:
            d = conf.data.qpos[self._dof_qpos] - self._q_rest_dof
            cost += float(self._posture_w2 @ (d * d))
        task = self.keypoint_tasks[0]
        if isinstance(task, KeypointTask):
            kp_error = task.last_error.reshape(-1, 3)
        else:
            kp_error = self.keypoint_positions() - self._targets
        self._keypoint_error = kp_error
        return W, e, mu, cost, kp_error

    def _with_jacobian(self, res: tuple) -> tuple:
        """``res`` of `_residual` with its Jacobian, computed now if it was left out (at the same configuration)."""
        if res[0] is not None:
            return res
        return (self.tasks[0].weighted_jacobian(self.configuration), *res[1:])

    def objective(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, c) of one IK step at the current configuration, as ``mink.build_ik`` assembles them (stacked weighted
        task residuals plus the LM damping on the diagonal); the fused path adds the posture task's terms
        (``cost^2`` on the diagonal, ``cost^2 (q - q_rest)``) directly."""
        return self._hessian(*self._residual()[:3])

    def _hessian(self, W: np.ndarray, e: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray]:
        H = W.T @ W
        c = -(e @ W)
        diag = self._lm + mu
        if self._posture_w2 is not None:
            diag = diag + self._posture_w2
            c += self._posture_w2 * (self.configuration.data.qpos[self._dof_qpos] - self._q_rest_dof)
        H.flat[:: self.model.nv + 1] += diag
        return H, c

    def _iterate(self, n: int, *, redetect: bool = False) -> int:
        """Up to ``n`` Levenberg-Marquardt iterations: a step that raises the objective is undone and the damping
        grows (x4), unless it measurably gets a penetrating pair out; an accepted one shrinks it (x0.5, down to
        ``options.damping``). Unreachable targets otherwise make full Gauss-Newton steps oscillate. The collision
        rows are found once, at the first iteration, and re-linearised for the next ones (``h - G (q - q_first)``)
        until the joints have moved ``REDETECT_STEP`` (``redetect``: found anew every iteration).
        Stops early when the keypoints are within ``tolerance_m``, or an iteration gains less than ``converged``."""
        data, opt, model = self.configuration.data, self.options, self.model
        res = self._residual(jacobian=False)
        cost = res[3]
        self._pressed = False
        """Whether the last accepted step left a pair at its minimum distance (then worth a check for penetration)."""
        if self._close_enough():
            return 0
        G = h0 = dist0 = None
        if self.collision is not None:
            G, h0, dist0 = self._collision_rows()
        h, dist = h0, dist0
        q_first = data.qpos.copy()
        moved = np.zeros(model.nv)
        done = 0
        for done in range(1, n + 1):
            if G is not None and done > 1:
                mujoco.mj_differentiatePos(model, moved, 1.0, q_first, data.qpos)
                if redetect or np.abs(moved).max() > REDETECT_STEP:
                    G, h0, dist0 = self._collision_rows()
                    q_first[:] = data.qpos
                    h, dist = h0, dist0
                else:
                    h, dist = h0 - G @ moved, dist0 - G @ moved
            res = self._with_jacobian(res)
            dq = self._qp_step(*self._hessian(*res[:3]), G, h)
            saved = data.qpos.copy()
            mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
            self.configuration.update()
            trial = self._residual(jacobian=False)
            if trial[3] > cost * (1 + 1e-9) + 1e-15:
                # a worse objective is worth it only to get out of a penetration, and only if it really does
                depth = -float(dist.min()) if dist is not None and len(dist) else 0.0
                if not (depth > 0 and self._penetration() < 0.9 * depth):
                    data.qpos[:] = saved
                    self.configuration.update()
                    self._keypoint_error = res[4]
                    self._lm = min(self._lm * 4.0, LM_DAMPING_MAX)
                    continue
            gain, cost, res = cost - trial[3], trial[3], trial
            if dist is not None and len(dist):  # a pair ends (by the rows) at or inside its minimum distance
                self._pressed = bool((dist - G @ dq).min() < self.options.collision_min_distance_m + 5e-4)
            self._lm = max(self._lm * 0.5, opt.damping)
            if np.abs(dq).max() < opt.step_tolerance or gain < opt.converged * (cost + gain) \
                    or self._close_enough():
                break
        return done

    def _close_enough(self) -> bool:
        """Every weighted keypoint within ``tolerance_m`` of its target (as of the last residual)."""
        e = self._keypoint_error
        if e is None:
            return False
        return bool(np.einsum("ij,ij->i", e, e)[self._weighted_rows].max() < self.options.tolerance_m ** 2)

    def _penetration(self) -> float:
        """Deepest penetration [m] among the avoided pairs now (0 without collision avoidance)."""
        if self.collision is None:
            return 0.0
        _, dist, _, _ = self.collision.contacts(self.configuration.data)
        return float(max(0.0, -dist.min())) if len(dist) else 0.0

    def _aim_frame_tasks(self) -> None:
        """A position-only FrameTask must aim at the frame's own current rotation, or the SE(3) log bends the
        position error by the (zero-cost) rotation error."""
        if self.options.fused_tasks:
            return
        data = self.configuration.data
        for task, (kind, i), p in zip(self.keypoint_tasks, self.frames, self._targets):
            xmat = data.site_xmat[i] if kind == "site" else data.xmat[i]
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(xmat.reshape(3, 3)), p))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint-limit bounds on the step (mink's ``ConfigurationLimit`` as simple bounds): ``gain (limit - q)``."""
        q = self.configuration.data.qpos[self._dof_qpos]
        gain, step = self.options.limit_gain, self._max_step
        return np.maximum(gain * (self._qlo - q), -step), np.minimum(gain * (self._qhi - q), step)

    def _collision_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """G, h of the collision limit now, and each row's distance [m]."""
        con = self.collision.compute_qp_inequalities(self.configuration, 1.0)
        if con.inactive:
            return np.zeros((0, self.model.nv)), np.zeros(0), np.zeros(0)
        return con.G, con.h, self.collision.last_dist

    def _couple(self, qpos: np.ndarray) -> None:
        """Put the mimic joints of ``qpos`` (in place) on their couplings."""
        if self.couplings is not None:
            self.couplings.project(qpos)

    def _qp_step(self, H: np.ndarray, c: np.ndarray, G: np.ndarray | None, h: np.ndarray | None) -> np.ndarray:
        lo, hi = self.bounds()
        if self.couplings is not None:  # solve for the independent joints: dq = E x
            E = self.couplings.E
            lo, hi = self.couplings.reduce_bounds(lo, hi)
            x = self._solve(E.T @ H @ E, E.T @ c, None if G is None else G @ E, h, lo, hi, E.shape[1])
            return E @ x
        return self._solve(H, c, G, h, lo, hi, self.model.nv)

    def _solve(self, H: np.ndarray, c: np.ndarray, G: np.ndarray | None, h: np.ndarray | None, lo: np.ndarray,
               hi: np.ndarray, n: int) -> np.ndarray:
        if G is not None and len(h):
            lower = np.concatenate([lo, UNBOUNDED_BELOW[:len(h)] if len(h) <= len(UNBOUNDED_BELOW)
                                    else np.full(len(h), -1e30)])
            x, _, exitflag, _ = daqp.solve(H, c, G, np.concatenate([hi, h]), lower)
            if exitflag >= 1:
                return np.asarray(x)
            # pushing every penetrating pair out and the joint limits disagree: only forbid going deeper
            x, _, exitflag, _ = daqp.solve(H, c, G, np.concatenate([hi, np.maximum(h, 0.0)]), lower)
            if exitflag >= 1:
                return np.asarray(x)
        x, _, exitflag, _ = daqp.solve(H, c, np.zeros((0, n)), hi, lo)
        return np.asarray(x) if exitflag >= 1 else np.zeros(n)

    def _cold_solve(self, targets: np.ndarray) -> int:
        """Solve from several seeds (the current pose, mid-range, random) and keep each finger's joints from the seed
        that brought its keypoints closest; when that mix makes fingers collide, keep the best collision-free seed."""
        opt, data, hand = self.options, self.configuration.data, self.hand
        start = data.qpos.copy()
        rng = np.random.default_rng(0)

        def seeds():
            yield start[hand.qpos_adr].copy()
            yield 0.5 * (hand.lower + hand.upper)
            while True:  # random seeds, collision-free where the hand allows it
                for _ in range(20):
                    seed = rng.uniform(hand.lower, hand.upper)
                    data.qpos[hand.qpos_adr] = seed
                    self._couple(data.qpos)
                    self.configuration.update()
                    if self._penetration() == 0.0:
                        break
                yield seed

        mixed = start.copy()
        best_err = np.full(len(self._finger_parts), np.inf)
        solutions: list[tuple[float, float, np.ndarray]] = []  # (penetration, error, qpos)
        total = 0
        for seed in itertools.islice(seeds(), opt.cold_seeds):
            data.qpos[:] = start
            data.qpos[hand.qpos_adr] = seed
            self._couple(data.qpos)
            self.configuration.update()
            total += self._iterate(opt.first_iterations)
            err = np.linalg.norm(self.keypoint_positions() - targets, axis=1)
            solutions.append((self._penetration(), float(err.max()), data.qpos.copy()))
            for f, (adr, rows) in enumerate(self._finger_parts):
                e = float(np.sqrt(np.sum((self._weights[rows] * err[rows]) ** 2)))  # the finger's share of the objective
                if e < best_err[f] - 1e-9:
                    best_err[f] = e
                    mixed[adr] = data.qpos[adr]
            if np.all(best_err < opt.cold_tolerance_m * self._finger_weight):
                break
        mixed[self.base_qpos_adr] = data.qpos[self.base_qpos_adr]
        self._couple(mixed)  # a finger's mimic joints follow the leaders it kept
        data.qpos[:] = mixed
        self.configuration.update()
        if self._penetration() > COLD_PENETRATION_M:
            data.qpos[:] = min(solutions, key=lambda s: (s[0] > COLD_PENETRATION_M, s[1]))[2]
            self.configuration.update()
        return total + self._iterate(opt.first_iterations)

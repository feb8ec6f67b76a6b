"""The kinematic reference's solver: damped (Levenberg-Marquardt) steps of the IK's QP, solved with daqp.

One iteration at the current configuration: min 1/2 dq'H dq + c'dq subject to the joint-limit bounds
``lo <= dq <= hi`` and the collision rows ``G dq <= h`` (soft: relaxed to "no deeper" when they and the limits
disagree). H and c stack the weighted task residuals as ``mink.build_ik`` does. `KinematicReference` owns the
state this mixin reads (configuration, tasks, collision limit, damping, posture weights).
"""

from __future__ import annotations

import itertools
import logging
import math

import daqp
import mink
import mujoco
import numpy as np

from t2r_toolkit.geometry import body_matrix
from t2r_toolkit.reference.limits import UNBOUNDED_BELOW, KeypointTask

log = logging.getLogger(__name__)

REDETECT_STEP = 0.08
"""[rad] after the joints moved this far within a frame the collision rows are found anew, not re-linearised."""
LM_DAMPING_MAX = 10.0
"""Ceiling of the adaptive Levenberg-Marquardt damping (the task costs are in hand lengths and radians)."""
FAST_ITERATIONS = 10
"""Iterations of a fast cold start from its seed (and of each retry)."""
RETRY_BAND_M = (2.5e-4, 2.5e-3)
"""[m] a cold-started finger this far from its targets (weighted RMS) is tried from other seeds: just short of them
usually means another branch of the finger's IK (LEAP's thumb) reaches them (on random reachable LEAP poses such
fingers end 0.25-2.7 mm short; on human inputs at LEAP's scale the fingers that do not reach end 3-4.4 mm off)."""
RETRY_SEEDS = 6
"""Seeds tried in all (each with ``FAST_ITERATIONS``): for each such finger, the nearest of its ``RETRY_POOL``
nearest whose joints differ from its solution by more than ``RETRY_APART_RAD`` (the same branch would end where it
did)."""
RETRY_POOL = 64
RETRY_APART_RAD = 0.5
FIX_STEP_FRACTION = 0.2
"""Step bound of the iterations that push a penetrating pair out, as a fraction of ``max_step``."""
COLD_PENETRATION_M = 5e-4
"""A cold-start seed penetrating deeper than this [m] is not used (see `SeedTable.seed`)."""
SEARCH_BAND_M = (2.5e-4, 3e-3)
"""[m] a finger still this far from its targets (weighted RMS) after a fast cold start's retries is most likely
on a wrong branch of reachable targets (random reachable LEAP poses: up to 2.7 mm): the search solves the frame.
Fingers that cannot reach (human inputs at LEAP's scale: 3-4.4 mm and more) keep the fast result."""


class LevenbergMarquardt:
    """The IK iterations of `KinematicReference` (see the module docstring)."""

    def _residual(self, jacobian: bool = True) -> tuple[np.ndarray | None, np.ndarray, float, float, np.ndarray | None]:
        """Stacked weighted task Jacobians W and errors e (mink's), their LM term, the objective, and the keypoint
        errors (n, 3) [m], at the current configuration. With ``jacobian=False``, W is None (`_with_jacobian` adds
        it while the configuration has not moved): a trial step needs only its cost, and the Jacobian is the larger
        part of a residual."""
        conf = self.configuration
        self._aim_frame_tasks()
        if len(self.tasks) == 1 and not jacobian and isinstance(self.tasks[0], KeypointTask):
            e, mu = self.tasks[0].compute_qp_error(conf)
            W = None
        elif not jacobian:  # several tasks, their weighted errors alone (mink's _weighted_residual, less W)
            es, mu = [], 0.0
            for task in self.tasks:
                if isinstance(task, KeypointTask):
                    et, m = task.compute_qp_error(conf)
                else:
                    et = task.cost * (-task.gain * task.compute_error(conf))
                    m = task.lm_damping * float(et @ et)
                es.append(et)
                mu += m
            W, e = None, np.concatenate(es)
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
            d = self._dof_values() - self._q_rest_dof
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
        conf = self.configuration
        if len(self.tasks) == 1:
            return (self.tasks[0].weighted_jacobian(conf), *res[1:])
        W = np.vstack([task.weighted_jacobian(conf) if isinstance(task, KeypointTask)
                       else task.cost[:, None] * task.compute_jacobian(conf) for task in self.tasks])
        return (W, *res[1:])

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
            c += self._posture_w2 * (self._dof_values() - self._q_rest_dof)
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
                    shift = G @ moved
                    h, dist = h0 - shift, dist0 - shift
            res = self._with_jacobian(res)
            dq = self._qp_step(*self._hessian(*res[:3]), G, h)
            saved = data.qpos.copy()
            mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
            self._forward(jacobians=False)  # the trial's cost needs positions only
            trial = self._residual(jacobian=False)
            if trial[3] > cost * (1 + 1e-9) + 1e-15:
                # a worse objective is worth it only to get out of a penetration, and only if it really does
                depth = -float(dist.min()) if dist is not None and len(dist) else 0.0
                if depth > 0:
                    self._forward()
                if not (depth > 0 and self._penetration() < 0.9 * depth):
                    data.qpos[:] = saved
                    self._forward(jacobians=depth > 0)  # else the Jacobians (cdof) are still those of saved
                    self._keypoint_error = res[4]
                    self._lm = min(self._lm * 4.0, LM_DAMPING_MAX)
                    continue
            else:
                self._forward()
            gain, cost, res = cost - trial[3], trial[3], trial
            if dist is not None and len(dist):  # a pair ends (by the rows) at or inside its minimum distance
                self._pressed = bool((dist - G @ dq).min() < self.options.collision_min_distance_m + 5e-4)
            self._lm = max(self._lm * 0.5, opt.damping)
            if np.abs(dq).max() < opt.step_tolerance or gain < opt.converged * (cost + gain) \
                    or self._close_enough():
                break
        return done

    def _forward(self, jacobians: bool = True) -> None:
        """Forward kinematics of the current qpos (mink's ``Configuration.update``); without ``jacobians`` the
        frames only (``mj_kinematics``, not ``mj_comPos``: a trial step's cost needs no Jacobian)."""
        if jacobians or self.model.neq:
            self.configuration.update()
        else:
            mujoco.mj_kinematics(self.model, self.configuration.data)

    def _close_enough(self) -> bool:
        """Every weighted keypoint within ``tolerance_m`` of its target (as of the last residual)."""
        e = self._keypoint_error
        if e is None:
            return False
        e = e[self._weighted_rows] if self._some_unweighted else e
        sq = e * e
        return bool((sq[:, 0] + sq[:, 1] + sq[:, 2]).max() < self.options.tolerance_m ** 2)

    def _penetration(self) -> float:
        """Deepest penetration [m] among the avoided pairs now (0 without collision avoidance)."""
        if self.collision is None:
            return 0.0
        dist = self._collision_rows()[2]
        return max(0.0, -float(dist.min())) if len(dist) else 0.0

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
        q = self._dof_values()
        gain, step = self.options.limit_gain, self._max_step
        return np.maximum(gain * (self._qlo - q), -step), np.minimum(gain * (self._qhi - q), step)

    def _dof_values(self) -> np.ndarray:
        """(nv,) the scalar joints' values per dof (qpos itself when every joint is a hinge or slide)."""
        qpos = self.configuration.data.qpos
        return qpos if self._dof_is_qpos else qpos[self._dof_qpos]

    def _collision_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """G, h of the collision limit now, and each row's distance [m]. Found once per configuration (object and
        fixture poses, pairs let through): a frame's last penetration check is the next frame's first query."""
        data = self.configuration.data
        at = data.qpos.tobytes() + self.collision.version.to_bytes(8, "little")
        if self.model.nmocap:
            at += data.mocap_pos.tobytes() + data.mocap_quat.tobytes()
        if self._rows_at is None or self._rows_at[0] != at:
            self._rows_at = (at, self.collision.rows_now(data))
        self.collision_rows = len(self._rows_at[1][2])  # rows of the last collision query
        return self._rows_at[1]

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
        """A cold start (``options.cold_start``): ``search`` solves from several seeds, ``fast`` from one."""
        if self.options.cold_start == "fast":
            return self._fast_cold_solve(targets)
        return self._search_cold_solve(targets)

    def _search_cold_solve(self, targets: np.ndarray) -> int:
        """Solve from the table's seed (`_seeded`) and ``cold_seeds`` more (the current pose, mid-range, random), keep
        each finger's joints from the seed that brought its keypoints closest; when that mix makes fingers collide,
        keep the best collision-free seed."""
        opt, data, hand = self.options, self.configuration.data, self.hand
        start = data.qpos.copy()
        rng = np.random.default_rng(0)
        table = self._seeded(targets)
        data.qpos[:] = start

        def seeds():
            yield table[hand.qpos_adr]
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
        best_err = np.full(len(self.seeds.fingers), np.inf)
        finger_weight = [math.sqrt(float(np.sum(self._weights[rows] ** 2))) for _, rows, _ in self.seeds.fingers]
        solutions: list[tuple[float, float, np.ndarray]] = []  # (penetration, error, qpos)
        total = 0
        for seed in itertools.islice(seeds(), 1 + opt.cold_seeds):  # the table's, then cold_seeds
            data.qpos[:] = start
            data.qpos[hand.qpos_adr] = seed
            self._couple(data.qpos)
            self.configuration.update()
            total += self._iterate(opt.first_iterations)
            err = np.linalg.norm(self.keypoint_positions() - targets, axis=1)
            solutions.append((self._penetration(), float(err.max()), data.qpos.copy()))
            for f, (adr, rows, _) in enumerate(self.seeds.fingers):
                e = float(np.sqrt(np.sum((self._weights[rows] * err[rows]) ** 2)))  # the finger's share of the objective
                if e < best_err[f] - 1e-9:
                    best_err[f] = e
                    mixed[adr] = data.qpos[adr]
            if np.all(best_err < opt.cold_tolerance_m * np.array(finger_weight)):
                break
        mixed[self.base_qpos_adr] = data.qpos[self.base_qpos_adr]
        self._couple(mixed)  # a finger's mimic joints follow the leaders it kept
        data.qpos[:] = mixed
        self.configuration.update()
        if self._penetration() > COLD_PENETRATION_M:
            data.qpos[:] = min(solutions, key=lambda s: (s[0] > COLD_PENETRATION_M, s[1]))[2]
            self.configuration.update()
        return total + self._iterate(opt.first_iterations)

    def _seeded(self, targets: np.ndarray) -> np.ndarray:
        """qpos with each finger from its nearest seed of the table (`SeedTable.seed`), not penetrating."""
        data, model = self.configuration.data, self.model

        def penetrating(qpos: np.ndarray) -> np.ndarray:
            data.qpos[:] = qpos
            mujoco.mj_kinematics(model, data)
            geoms, dist, _, _ = self.collision.contacts(data)
            return geoms[dist < -COLD_PENETRATION_M]

        return self.seeds.seed(data.qpos.copy(), targets, body_matrix(data, self.hand.base_body_id),
                               self.keypoint_positions(), penetrating if self.collision is not None else None)

    def _fast_cold_solve(self, targets: np.ndarray) -> int:
        """A fast cold start (`_table_cold_solve`); where it leaves fingers penetrating deeper than
        ``COLD_PENETRATION_M`` (fingers seeded into each other, backed off and tunnelling on the way back) or a
        finger in ``SEARCH_BAND_M``, the search (`_search_cold_solve`) solves the frame again from the same start
        (6 of 73 cold starts on LEAP's human inputs), so a fast cold start never outputs a penetrating hand."""
        data = self.configuration.data
        start = data.qpos.copy()
        done = self._table_cold_solve(targets)
        errors = self._finger_errors(targets)
        short = bool(np.any((errors > SEARCH_BAND_M[0]) & (errors < SEARCH_BAND_M[1])))
        if not short and (self.collision is None or self._penetration() <= COLD_PENETRATION_M):
            return done
        data.qpos[:] = start
        self.configuration.update()
        return done + self._search_cold_solve(targets)

    def _table_cold_solve(self, targets: np.ndarray) -> int:
        """Each finger from its nearest seed of the table (`SeedTable`) or where it is, whichever puts its keypoints
        closer to ``targets``, avoiding seeds that penetrate deeper than ``COLD_PENETRATION_M``; then up to
        ``FAST_ITERATIONS``. A finger that ends just short of its targets (``RETRY_BAND_M``: another branch of its
        IK may reach them) is tried from seeds on other branches."""
        data = self.configuration.data
        T_base = body_matrix(data, self.hand.base_body_id)
        data.qpos[:] = self._seeded(targets)
        self.configuration.update()
        done = self._iterate(FAST_ITERATIONS)
        lo, hi = RETRY_BAND_M
        errors = self._finger_errors(targets)
        missed = [f for f, e in enumerate(errors) if lo < e < hi]
        if not missed:
            return done
        nearest = self.seeds.nearest(targets, T_base, RETRY_POOL)
        tries = RETRY_SEEDS
        for f in sorted(missed, key=lambda f: errors[f]):  # the nearest misses first: most likely another branch
            adr = self.seeds.fingers[f][0]
            pool = np.concatenate([self._middle[adr][None], nearest[f][0]])  # mid-range, then the table's nearest
            other = np.abs(pool - data.qpos[adr]).max(axis=1) > RETRY_APART_RAD  # another branch, not this one
            for q in pool[other][:tries]:
                tries -= 1
                kept = data.qpos.copy()
                data.qpos[adr] = q
                self._couple(data.qpos)
                self.configuration.update()
                done += self._iterate(FAST_ITERATIONS)
                e = self._finger_errors(targets)
                if e[f] < errors[f] and (self.collision is None or self._penetration() <= COLD_PENETRATION_M):
                    errors = e
                    if e[f] <= lo:
                        break
                else:
                    data.qpos[:] = kept
                    self.configuration.update()
        return done

    def _finger_errors(self, targets: np.ndarray) -> np.ndarray:
        """Weighted RMS distance [m] of each seeded finger's keypoint frames to ``targets`` now."""
        d = self.keypoint_positions() - targets
        return np.array([math.sqrt(float(np.sum(self._weights[rows, None] ** 2 * d[rows] ** 2))
                                   / float(np.sum(self._weights[rows] ** 2))) for _, rows, _ in self.seeds.fingers])

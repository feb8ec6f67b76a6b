"""Mimic joints (URDF ``<mimic>``, MuJoCo joint equalities ``q_m = c0 + c1 q_leader``) as a linear reduction.

A solver that moves only the independent joints and derives the mimic ones keeps every coupling
exact at every frame, cold starts included, and has fewer variables: `Couplings.E` maps an
independent step ``x (nr,)`` to the full step ``dq = E x (nv,)``; `Couplings.project` puts the mimic
joints of a ``qpos`` on their couplings; `Couplings.reduce` turns a QP over ``dq`` into one over
``x`` (the mimic joints' step bounds become bounds on their leaders).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

SCALAR = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


@dataclass(frozen=True)
class Couplings:
    E: np.ndarray
    """(nv, nr): full joint velocity of an independent one."""
    free: np.ndarray
    """(nr,) the independent dof indices."""
    mimic_qpos: np.ndarray
    leader_qpos: np.ndarray
    mimic_dof: np.ndarray
    leader_dof: np.ndarray
    multiplier: np.ndarray
    offset: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel) -> Couplings | None:
        """The model's joint equalities as a reduction; None when it has none, or one that is not a linear
        coupling of two scalar joints (then a solver keeps its soft equality task)."""
        rows = []
        for e in range(model.neq):
            if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[e]:
                return None
            j1, j2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
            c = model.eq_data[e, :5]
            if j2 < 0 or np.any(c[2:] != 0) or int(model.jnt_type[j1]) not in SCALAR or int(model.jnt_type[j2]) not in SCALAR:
                return None
            rows.append((j1, j2, float(c[1]), float(c[0])))
        if not rows:
            return None
        mimic = {j1 for j1, _, _, _ in rows}
        if any(j2 in mimic for _, j2, _, _ in rows):
            return None  # chained mimics: not handled
        mimic_dof = np.array([model.jnt_dofadr[j1] for j1, _, _, _ in rows])
        free = np.array([v for v in range(model.nv) if v not in set(mimic_dof.tolist())])
        column = {int(v): k for k, v in enumerate(free)}
        E = np.zeros((model.nv, len(free)))
        E[free, np.arange(len(free))] = 1.0
        for (j1, j2, mult, _), v in zip(rows, mimic_dof):
            E[v, column[int(model.jnt_dofadr[j2])]] = mult
        return cls(E=E, free=free, mimic_qpos=np.array([model.jnt_qposadr[j1] for j1, _, _, _ in rows]),
                   leader_qpos=np.array([model.jnt_qposadr[j2] for _, j2, _, _ in rows]), mimic_dof=mimic_dof,
                   leader_dof=np.array([model.jnt_dofadr[j2] for _, j2, _, _ in rows]),
                   multiplier=np.array([m for _, _, m, _ in rows]), offset=np.array([o for _, _, _, o in rows]))

    def project(self, qpos: np.ndarray) -> None:
        """Set every mimic joint of ``qpos`` (in place) from its leader."""
        qpos[self.mimic_qpos] = self.offset + self.multiplier * qpos[self.leader_qpos]

    def reduce_bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step bounds (nv,) -> bounds on the independent step (nr,): each mimic joint's bound divided by its
        multiplier tightens its leader's."""
        column = {int(v): k for k, v in enumerate(self.free)}
        rlo, rhi = lo[self.free].copy(), hi[self.free].copy()
        for v, leader, m in zip(self.mimic_dof, self.leader_dof, self.multiplier):
            if m == 0:
                continue
            a, b = lo[v] / m, hi[v] / m
            a, b = (a, b) if m > 0 else (b, a)
            k = column[int(leader)]
            rlo[k], rhi[k] = max(rlo[k], a), min(rhi[k], b)
        rlo = np.minimum(rlo, rhi)  # a leader pinned by its mimic's limit: no step either way
        return rlo, rhi

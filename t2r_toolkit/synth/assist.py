"""The weak virtual controller: help the object along its intended path while the hand keeps real contact.

Some human skills are beyond a scripted controller (keeping an eraser pressed flat while rubbing, holding a
turning object without a slip). As in DexMachina's curriculum, a bounded PD wrench on the object's centre of
mass pulls it towards where the demonstrator intends it to be, but **only while the hand touches the object**;
without contact the object is left to physics. The script names the intended pose (an `AssistGoal`: most
often "where the object would be if it moved rigidly with the hand since the grasp"), the bounds come from
`AssistConfig`, and every control step's force and torque are logged, so a demonstration says exactly how much
help it got (`AssistLog.summary`, written to the metadata as ``assistance`` and to the ``/synth/assist`` stream).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from t2r_toolkit.synth.config import AssistConfig


@dataclass(frozen=True)
class AssistGoal:
    """Where the object should be: ``target()`` -> ``T_world_obj (4, 4)``, and which parts to help."""

    target: Callable[[], np.ndarray]
    position: bool = True
    """Help its position (a force)."""
    rotation: bool = True
    """Help its orientation (a torque)."""
    name: str = "follow"
    """What the help is for (logged)."""


def _deadband(v: np.ndarray, tolerance: float) -> np.ndarray:
    """``v`` shortened by ``tolerance`` (zero inside it)."""
    n = float(np.linalg.norm(v))
    return v * (1.0 - tolerance / n) if n > tolerance else np.zeros_like(v)


def _clip(v: np.ndarray, bound: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (bound / n) if n > bound else v


class Assist:
    """Computes and applies the bounded wrench on the object body (``data.xfrc_applied``)."""

    def __init__(self, model: mujoco.MjModel, body_id: int, cfg: AssistConfig):
        self.cfg = cfg
        self.body_id = body_id
        self._vel = np.zeros(6)
        self._R = np.zeros(9)
        self._err = np.zeros(3)
        self._model = model

    def wrench(self, data: mujoco.MjData, goal: AssistGoal | None, touching: bool) -> np.ndarray:
        """(6,) [N, N m] world force and torque for this control step (zeros without a goal or contact)."""
        out = np.zeros(6)
        if goal is None or not touching or not self.cfg.enabled:
            return out
        T = goal.target()
        b = self.body_id
        # velocity of the body's centre of mass in the world frame: [angular, linear]
        mujoco.mj_objectVelocity(self._model, data, mujoco.mjtObj.mjOBJ_BODY, b, self._vel, 0)
        if goal.position:
            err = _deadband(T[:3, 3] - data.xpos[b], self.cfg.position_tolerance_m)
            if err.any():
                force = self.cfg.kp_force * err - self.cfg.kd_force * self._vel[3:]
                out[:3] = _clip(force, self.cfg.max_force_n)
        if goal.rotation:
            q_des, q = np.zeros(4), data.xquat[b].copy()
            mujoco.mju_mat2Quat(q_des, np.ascontiguousarray(T[:3, :3]).reshape(9))
            mujoco.mju_subQuat(self._err, q_des, q)  # rotation vector q -> q_des, in the body frame
            err = _deadband(data.xmat[b].reshape(3, 3) @ self._err, np.radians(self.cfg.rotation_tolerance_deg))
            if err.any():
                torque = self.cfg.kp_torque * err - self.cfg.kd_torque * self._vel[:3]
                out[3:] = _clip(torque, self.cfg.max_torque_nm)
        return out

    def apply(self, data: mujoco.MjData, wrench: np.ndarray) -> None:
        """Hold ``wrench`` on the body until the next call (MuJoCo applies it at the centre of mass)."""
        data.xfrc_applied[self.body_id] = wrench


class AssistLog:
    """Per-control-step record of the help given: (N, 6) wrenches and whether a goal was active."""

    def __init__(self):
        self._rows: list[np.ndarray] = []
        self._t: list[float] = []

    def add(self, t: float, wrench: np.ndarray) -> None:
        self._t.append(float(t))
        self._rows.append(np.asarray(wrench, float).copy())

    @property
    def t(self) -> np.ndarray:
        return np.asarray(self._t)

    @property
    def wrenches(self) -> np.ndarray:
        """(N, 6) [N, N m] force then torque, world frame."""
        return np.asarray(self._rows).reshape(-1, 6)

    def summary(self, cfg: AssistConfig, allowed: bool = True) -> dict[str, float | bool]:
        """The ``assistance`` metadata: whether help was allowed in this attempt, the bounds, mean/max force and
        torque, the fraction of steps assisted, and the impulse given [N s] (force integrated over time)."""
        w = self.wrenches
        f = np.linalg.norm(w[:, :3], axis=1) if len(w) else np.zeros(1)
        tau = np.linalg.norm(w[:, 3:], axis=1) if len(w) else np.zeros(1)
        active = (f > 0) | (tau > 0)
        dt = float(np.median(np.diff(self.t))) if len(self._t) > 1 else 0.0
        return {
            "allowed": bool(cfg.enabled and allowed),
            "bound_force_n": cfg.max_force_n,
            "bound_torque_nm": cfg.max_torque_nm,
            "mean_force_n": round(float(f.mean()), 4),
            "max_force_n": round(float(f.max()), 4),
            "mean_torque_nm": round(float(tau.mean()), 5),
            "max_torque_nm": round(float(tau.max()), 5),
            "fraction_assisted": round(float(active.mean()), 4),
            "impulse_ns": round(float(f.sum() * dt), 4),
        }

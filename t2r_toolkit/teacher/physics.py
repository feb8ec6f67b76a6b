"""The teacher's N simulations behind one small interface, so that `TeacherEnv` runs on either physics engine:

    physics = make_physics(scene, models, config.env)     # models: one compiled scene per env
    physics.qpos, physics.qvel, physics.ctrl, physics.sensordata      # (N, n) host arrays the env reads/writes
    physics.simulate(guided, held, nstep)                 # one control step (see `CPhysics.simulate`)
    physics.reset(ids); physics.forward(ids); physics.step(mask, 1)

- ``mujoco`` (`CPhysics`): C MuJoCo's `mujoco.batch.Batch` on CPU threads; its arrays are the batch's own memory.
- ``warp`` (`t2r_toolkit.teacher.physics_warp.WarpPhysics`): MuJoCo Warp's worlds on a GPU (or Warp's CPU
  device); the arrays are host mirrors, written to the device before and read back after each call.

Semantics both keep: a method given ``ids`` (indices) or a ``mask`` (N,) bool changes only those worlds' arrays;
``simulate`` steps every world ``nstep`` times, the guided ones with their object held on ``held`` (zero velocity)
before every physics step and after the last; ``unstable()`` counts, per world, the steps whose state blew up.
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import mujoco.batch
import numpy as np

from t2r_toolkit.errors import T2RError

_UNSTABLE = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                              mujoco.mjtWarning.mjWARN_BADQACC)]


class PhysicsError(T2RError):
    """A physics backend that is not installed or cannot simulate the scene."""


class Physics(Protocol):
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    sensordata: np.ndarray

    def simulate(self, guided: np.ndarray, held: np.ndarray, nstep: int) -> None: ...

    def step(self, mask: np.ndarray | None, nstep: int) -> None: ...

    def reset(self, ids: np.ndarray) -> None: ...

    def forward(self, ids: np.ndarray) -> None: ...

    def unstable(self) -> np.ndarray: ...


class CPhysics:
    """C MuJoCo: one `mujoco.MjData` per world in a `mujoco.batch.Batch` (``threads``: 0 = every CPU)."""

    def __init__(self, models: list[mujoco.MjModel], object_qadr: np.ndarray, object_vadr: np.ndarray, *,
                 threads: int = 0):
        self.batch = b = mujoco.batch.Batch(models[0], len(models), nthread=threads)
        if any(m is not models[0] for m in models):
            b.set_models(models)
        self._qadr, self._vadr = object_qadr, object_vadr
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.sensordata = b.bind("sensordata")

    def _hold(self, rows: np.ndarray, held: np.ndarray) -> None:
        self.qpos[rows[:, None], self._qadr] = held
        self.qvel[rows[:, None], self._vadr] = 0.0

    def simulate(self, guided: np.ndarray, held: np.ndarray, nstep: int) -> None:
        """Free worlds ``nstep`` physics steps; guided worlds the same with the object held on ``held`` (N, nq_obj)
        before every step and after the last (`Reconstructor`'s guided hold)."""
        b = self.batch
        if not guided.any():
            b.step(nstep=nstep)
            return
        if not guided.all():
            b.step(ids=~guided, nstep=nstep)
        g = np.flatnonzero(guided)
        for _ in range(nstep):
            self._hold(g, held[g])
            b.step(ids=guided, nstep=1)
        self._hold(g, held[g])

    def step(self, mask: np.ndarray | None, nstep: int) -> None:
        self.batch.step(nstep=nstep) if mask is None else self.batch.step(ids=mask, nstep=nstep)

    def reset(self, ids: np.ndarray) -> None:
        self.batch.reset(ids, stage=int(mujoco.mjtStage.mjSTAGE_NONE))

    def forward(self, ids: np.ndarray) -> None:
        self.batch.forward(ids)

    def unstable(self) -> np.ndarray:
        """(N,) MuJoCo's warnings of a bad qpos, qvel or qacc (it resets such a world) so far."""
        return self.batch.warning[:, _UNSTABLE, 1].sum(axis=1).astype(np.int64)


def make_physics(backend: str, models: list[mujoco.MjModel], object_qadr: np.ndarray, object_vadr: np.ndarray, *,
                 threads: int = 0, warp=None) -> Physics:
    """The physics of ``backend`` (``mujoco`` or ``warp``, `EnvConfig.backend`) for one world per model;
    ``warp``: the `WarpConfig`."""
    if backend == "mujoco":
        return CPhysics(models, object_qadr, object_vadr, threads=threads)
    if backend == "warp":
        from t2r_toolkit.teacher.physics_warp import WarpPhysics

        return WarpPhysics(models, object_qadr, object_vadr, config=warp)
    raise PhysicsError(f"physics backend {backend!r}: expected mujoco or warp")

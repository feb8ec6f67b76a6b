"""Contact reconstruction of many demonstrations at once: K worlds of one hand stepped in `mujoco.batch.Batch` threads.

`BatchReconstructor` is K `Reconstructor` runs side by side: each world has its own task scene (another task,
object or seed: its own compiled model), its own frames, mode (tracked, free or guided) and length, and its
outputs (forces, contacts, object poses, the task tracker's score) are those of a `Reconstructor` given the
same inputs, bit for bit. The physics of all worlds runs in MuJoCo's threads without the GIL; what stays in
Python per frame is writing each world's targets and held pose, and reading its sensors.

    batch = BatchReconstructor.of(spec, [build_a, build_b], modes="free", threads=0)   # 0: every core
    outs = batch.run([t_a, t_b], [q_a, q_b], [q_base_a, q_base_b], [poses_a, poses_b])  # [Reconstruction]
    states = batch.step(ids, q_target, q_base_target, dt, poses)    # one frame of worlds ``ids``: [ContactState]

`step` serves a closed-loop caller (a policy that reads each world's state before its next targets); `run` an
open-loop one (a retargeted trajectory per world). Worlds whose models share one state layout (the same sizes
and addresses: most demonstrations of one task) share one `mujoco.batch.Batch`; a scene of another layout (a
drawer's slide joint, an object of another geom count) gets a batch of its own, stepped after the first.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import mujoco
import mujoco.batch
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.sim.handsim import LAYOUT, ROBOT_PREFIX, HandObjectScene
from t2r_toolkit.sim.reconstruct import (
    CONTACT_THRESHOLD_N,
    ContactState,
    Mode,
    Reconstruction,
    check_mode,
    check_poses,
    is_held,
    new_tracker,
    reconstruction,
    substeps_of,
)

_POSITION = int(mujoco.mjtStage.mjSTAGE_POS)
"""`Batch.forward` to this stage is `Reconstructor`'s ``mj_fwdPosition`` + ``mj_sensorPos`` after a held frame."""


def check_threads(threads) -> int:
    """A thread count: an integer >= 0 (0: every core)."""
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 0:
        raise T2RError(f"threads {threads!r}: expected an integer >= 0 (0: every core)")
    return int(threads)


def _layout_key(scene: HandObjectScene) -> tuple:
    """What worlds stepped in one batch with shared addresses must agree on."""
    m = scene.model
    return (tuple(getattr(m, k) for k in LAYOUT), scene.object_free, scene.object_body,
            *(a.tobytes() for a in (scene.q_adr, scene.v_adr, scene.actuators, scene.object_qadr, scene.object_vadr,
                                    scene.lower, scene.upper, m.sensor_adr, m.sensor_objid, m.sensor_type)))


class _Group:
    """The worlds of one layout in one persistent `mujoco.batch.Batch` (each world on its own scene's model)."""

    def __init__(self, scenes: list[HandObjectScene], threads: int):
        self.scene = scenes[0]  # its addresses are every world's (`_layout_key`)
        self.batch = b = mujoco.batch.Batch(self.scene.model, len(scenes), nthread=threads, persistent=True)
        b.set_models([s.model for s in scenes])
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.sensordata, self.xpos, self.xquat = b.bind("sensordata"), b.bind("xpos"), b.bind("xquat")
        qa, va = self.scene.object_qadr, self.scene.object_vadr  # contiguous (one joint)
        self._qslice, self._vslice = slice(int(qa[0]), int(qa[-1]) + 1), slice(int(va[0]), int(va[-1]) + 1)

    def ids(self, rows: np.ndarray) -> np.ndarray | None:
        """``rows`` as a batch call's ``ids``: None for every world (a call with ids costs 15-30 us more)."""
        return None if len(rows) == self.batch.nsim else rows

    def holder(self, rows: np.ndarray, object_q: np.ndarray) -> Callable[[], None]:
        """A call that puts the object of worlds ``rows`` on ``object_q`` (n, 7 | 1) with zero velocity
        (`HandObjectScene.hold`), its indexing worked out once for the many substeps of a frame."""
        qpos, qvel = self.qpos, self.qvel
        if len(rows) == self.batch.nsim:  # every world: plain slices, the poses in row order
            q, qs, vs = object_q[np.argsort(rows)], self._qslice, self._vslice

            def hold() -> None:
                qpos[:, qs] = q
                qvel[:, vs] = 0.0
        else:
            qi, vi = (rows[:, None], self.scene.object_qadr), (rows[:, None], self.scene.object_vadr)

            def hold() -> None:
                qpos[qi] = object_q
                qvel[vi] = 0.0
        return hold

    def advance(self, rows: np.ndarray, substeps: np.ndarray, held: np.ndarray, object_q: np.ndarray) -> None:
        """Step worlds ``rows`` ``substeps`` (n,) physics steps each; the ``held`` (n,) ones with their object on
        ``object_q`` (h, 7 | 1) before every step and after the last (`Reconstructor.step`'s hold)."""
        b = self.batch
        if not held.any():
            for n in np.unique(substeps):
                b.step(ids=self.ids(rows[substeps == n]), nstep=int(n))
            return
        done = 0
        for n in np.unique(substeps):  # the free worlds step along, one substep a call
            live = substeps >= n  # the worlds that still step in substeps done..n-1
            hold, ids = self.holder(rows[held & live], object_q[live[held]]), self.ids(rows[live])
            for _ in range(done, int(n)):
                hold()
                b.step(ids=ids, nstep=1)
            done = int(n)
        self.holder(rows[held], object_q)()
        b.forward(ids=self.ids(rows[held]), stage=_POSITION)


class BatchReconstructor:
    """K worlds of one hand, each a `Reconstructor` (see the module docstring); ``threads``: 0 = every core."""

    def __init__(self, scenes: Sequence[HandObjectScene], *, modes: Mode | Sequence[Mode] = "tracked",
                 threshold: float = CONTACT_THRESHOLD_N, guide_after: float | None | Sequence[float | None] = None,
                 track_task: bool = True, threads: int = 0):
        self.threads = check_threads(threads)
        self.scenes = list(scenes)
        K = len(self.scenes)
        if not K:
            raise T2RError("a batched reconstruction needs at least one world")
        hands = {s.spec.name for s in self.scenes}
        if len(hands) > 1:
            named = ", ".join(f"world {i}: {s.spec.name!r}" for i, s in enumerate(self.scenes))
            raise T2RError(f"a batched reconstruction steps one hand; got {len(hands)} ({named})")
        self.modes = [modes] * K if isinstance(modes, str) else list(modes)
        self.guide_after = list(guide_after) if isinstance(guide_after, Sequence) else [guide_after] * K
        if len(self.modes) != K or len(self.guide_after) != K:
            raise T2RError(f"{K} worlds: expected one mode and one guide_after per world, got "
                           f"{len(self.modes)} and {len(self.guide_after)}")
        for mode, after in zip(self.modes, self.guide_after):
            check_mode(mode, after)
        self.threshold, self.track_task = threshold, track_task
        keys: dict[tuple, list[int]] = {}
        for i, s in enumerate(self.scenes):
            keys.setdefault(_layout_key(s), []).append(i)
        self.groups = [_Group([self.scenes[i] for i in ids], self.threads) for ids in keys.values()]
        self._where = np.zeros((K, 2), int)
        """(K, 2) each world's group and row in it."""
        for g, ids in enumerate(keys.values()):
            self._where[ids] = np.c_[np.full(len(ids), g), np.arange(len(ids))]
        self.timestep = np.array([s.model.opt.timestep for s in self.scenes])
        self.t = np.zeros(K)
        self.trackers = [None] * K
        self._data = [mujoco.MjData(s.model) if track_task else None for s in self.scenes]
        """Each world's state for its task tracker, copied out of the batch after each frame."""

    @classmethod
    def of(cls, spec: HandSpec, builds: Sequence[Callable], **kw) -> BatchReconstructor:
        """One world per task builder (``build(scene) -> TaskInstance``, as `Reconstructor` takes)."""
        return cls([HandObjectScene(spec, build, prefix=ROBOT_PREFIX) for build in builds], **kw)

    @property
    def worlds(self) -> int:
        return len(self.scenes)

    @property
    def regions(self) -> tuple[str, ...]:
        return self.scenes[0].regions

    def _by_group(self, ids: np.ndarray):
        """(group, positions of ``ids`` in it, its rows) for each group that ``ids`` touch."""
        where = self._where[ids]
        for g in np.unique(where[:, 0]):
            at = np.flatnonzero(where[:, 0] == g)
            yield self.groups[g], at, where[at, 1]

    def reset(self, ids: Sequence[int], q: np.ndarray, q_base: np.ndarray,
              object_pose: Sequence[np.ndarray | None] | None = None) -> None:
        """Start worlds ``ids`` at joint angles ``q (n, dof)``, base joints ``q_base (n, 6)`` and their object at
        ``object_pose`` (n rows of (7,) or None: the scene's own pose), as `Reconstructor.reset`."""
        ids = np.asarray(ids, int)
        q_full = np.concatenate([np.asarray(q, float), np.asarray(q_base, float)], axis=1)
        poses = [None] * len(ids) if object_pose is None else list(object_pose)
        for group, at, rows in self._by_group(ids):
            group.batch.reset(rows, stage=int(mujoco.mjtStage.mjSTAGE_NONE))
            target = group.scene.clip(q_full[at])
            group.qpos[rows[:, None], group.scene.q_adr] = target
            group.ctrl[rows[:, None], group.scene.actuators] = target
            for j, row in zip(at, rows):
                if poses[j] is not None:
                    group.holder(np.array([row]), self.scenes[ids[j]].object_q(poses[j])[None])()
            group.batch.forward(rows)
        for i in ids:
            self.trackers[i] = new_tracker(self.scenes[i], self.modes[i], self.track_task)
        self.t[ids] = 0.0

    def step(self, ids: Sequence[int], q_target: np.ndarray, q_base_target: np.ndarray, dt: Sequence[float],
             object_pose: Sequence[np.ndarray | None] | None = None) -> list[ContactState]:
        """Advance worlds ``ids`` one frame: ``dt`` (n,) [s] towards the targets ``q_target (n, dof)``,
        ``q_base_target (n, 6)``; ``object_pose``: each world's tracked (or reference) pose (7,), or None where it
        is not held. Returns each world's `ContactState` (its ``compute_ms``: the frame's wall time over n)."""
        start = time.perf_counter()
        ids = np.asarray(ids, int)
        poses = [None] * len(ids) if object_pose is None else list(object_pose)
        held = np.array([is_held(self.modes[i], self.t[i], self.guide_after[i]) for i in ids], bool)
        for j in np.flatnonzero(held):
            if poses[j] is None:
                raise T2RError(f"world {ids[j]}: {self.modes[ids[j]]} reconstruction needs the object pose every "
                               "frame")
        substeps = np.array([substeps_of(float(d), self.timestep[i]) for d, i in zip(dt, ids)], int)
        q_full = np.concatenate([np.asarray(q_target, float), np.asarray(q_base_target, float)], axis=1)
        forces = np.zeros((len(ids), len(self.regions)))
        pose = np.zeros((len(ids), 7))
        for group, at, rows in self._by_group(ids):
            scene = group.scene
            # `Reconstructor.step`'s arithmetic: hand joints clipped to their limits
            group.ctrl[rows[:, None], scene.actuators] = np.minimum(np.maximum(q_full[at], scene.lower), scene.upper)
            h = held[at]
            object_q = np.array([self.scenes[ids[j]].hold_q(poses[j]) for j in at[h]]).reshape(
                int(h.sum()), len(scene.object_qadr))
            group.advance(rows, substeps[at], h, object_q)
            forces[at] = scene.region_forces(group.sensordata[rows])
            body = scene.object_body
            pose[at] = np.concatenate([group.xpos[rows, body], group.xquat[rows, body]], axis=1)
        self.t[ids] += substeps * self.timestep[ids]
        for j, i in enumerate(ids):
            tracker = self.trackers[i]
            if tracker is not None:
                group, row = self.groups[self._where[i, 0]], int(self._where[i, 1])
                group.batch.get_data(row, self._data[i])
                tracker.update(self.scenes[i].model, self._data[i], float(self.t[i]))
        ms = 1000 * (time.perf_counter() - start) / len(ids)
        contact = forces >= self.threshold
        return [ContactState(float(self.t[i]), contact[j], forces[j], pose[j], ms) for j, i in enumerate(ids)]

    def run(self, t: Sequence[np.ndarray], q: Sequence[np.ndarray], q_base: Sequence[np.ndarray],
            object_pose: Sequence[np.ndarray | None]) -> list[Reconstruction]:
        """Every world's whole trajectory, as `Reconstructor.run` per world: world i's timestamps ``t[i] (T_i,)``,
        targets ``q[i] (T_i, dof)``, ``q_base[i] (T_i, 6)`` and object poses ``object_pose[i] (T_i, 7)`` (None:
        free). Each world ends at its own length."""
        K = self.worlds
        if not len(t) == len(q) == len(q_base) == len(object_pose) == K:
            raise T2RError(f"{K} worlds: expected one trajectory per world, got {len(t)}")
        for mode, poses in zip(self.modes, object_pose):
            check_poses(mode, poses)
        lengths = np.array([len(x) for x in t])
        dts = [np.diff(x, prepend=x[0]) for x in t]
        R = len(self.regions)
        contact = [np.zeros((n, R), bool) for n in lengths]
        forces = [np.zeros((n, R)) for n in lengths]
        poses_out = [np.zeros((n, 7)) for n in lengths]
        ms = [np.zeros(n) for n in lengths]
        ids = np.flatnonzero(lengths > 0)
        self.reset(ids, [q[i][0] for i in ids], [q_base[i][0] for i in ids],
                   [None if object_pose[i] is None else object_pose[i][0] for i in ids])
        for k in range(int(lengths.max(initial=0))):
            ids = np.flatnonzero(lengths > k)
            dt = [float(dts[i][k]) if k else self.timestep[i] for i in ids]
            states = self.step(ids, [q[i][k] for i in ids], [q_base[i][k] for i in ids], dt,
                               [None if object_pose[i] is None else object_pose[i][k] for i in ids])
            for i, state in zip(ids, states):
                contact[i][k], forces[i][k] = state.contact, state.forces
                poses_out[i][k], ms[i][k] = state.object_pose, state.compute_ms
        return [reconstruction(t[i], contact[i], forces[i], poses_out[i], ms[i], self.regions, self.modes[i],
                               self.trackers[i]) for i in range(K)]

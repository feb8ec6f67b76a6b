"""Contact reconstruction: put the retargeted robot hand and the tracked object together in simulation.

Given robot targets over time (any retargeter's joint targets and floating-base targets) and the object's
tracked pose over time, `Reconstructor` drives the hand with its position actuators and reads each tactile
region's contact force from the region sensors; a region is in contact at >= 0.5 N (configurable).

Modes (how the object moves):
- ``tracked``: the object is held on its tracked pose every physics step (kinematic);
- ``free``: the object moves only by physics from its initial pose (what a robot replay would do);
- ``guided``: physics until ``guide_after`` [s], then held on its reference (the RL curriculum's mode).

The same `Reconstructor.step` runs offline (``t2r eval``) and per tick in the live loop, so the two agree.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.sim.handsim import ROBOT_PREFIX, HandObjectScene

Mode = Literal["tracked", "free", "guided"]
CONTACT_THRESHOLD_N = 0.5
"""[N] the paper's simulated-contact threshold, for fingertip and palm regions alike."""


@dataclass(frozen=True)
class ContactState:
    """The reconstructed contacts of one frame."""

    t: float
    """[s]"""
    contact: np.ndarray
    """(K,) bool, in the hand file's region order."""
    forces: np.ndarray
    """(K,) [N] net contact force per region."""
    object_pose: np.ndarray
    """(7,) the simulated object pose after the frame."""
    compute_ms: float


@dataclass(frozen=True)
class Reconstruction:
    """A whole trajectory: ``c_R (T, K)``, forces, simulated object poses, per-frame timing."""

    t: np.ndarray
    contact: np.ndarray
    forces: np.ndarray
    object_pose: np.ndarray
    compute_ms: np.ndarray
    regions: tuple[str, ...]
    mode: str
    completion: float | None = None
    failure: str | None = None
    success: bool | None = None
    """The task's own success: completion at its success level and no failure (None without a task tracker)."""
    details: dict = field(default_factory=dict)


class Reconstructor:
    """One hand + one task scene; `step` advances one frame of targets.

    ``task_instance_builder(scene) -> TaskInstance`` adds the task (table, object) to the scene; the hand is
    attached at the world origin so that its floating-base joints are its root pose in the world.
    """

    def __init__(self, spec: HandSpec, build_task, *, mode: Mode = "tracked", threshold: float = CONTACT_THRESHOLD_N,
                 guide_after: float | None = None, track_task: bool = True):
        check_mode(mode, guide_after)
        self.scene = HandObjectScene(spec, build_task, prefix=ROBOT_PREFIX)
        self.instance, self.model, self.hand = self.scene.instance, self.scene.model, self.scene.hand
        self.data = mujoco.MjData(self.model)
        # views of the object's joint in this world's state: holding it each physics step writes them directly
        # (the scene's N-world `hold` indexes (1, nq) rows, a few microseconds a substep)
        qa, va = self.scene.object_qadr, self.scene.object_vadr
        self._object_qpos = self.data.qpos[qa[0]:qa[-1] + 1]
        self._object_qvel = self.data.qvel[va[0]:va[-1] + 1]
        self.mode, self.threshold, self.guide_after = mode, threshold, guide_after
        self.track_task = track_task
        self.tracker = self._new_tracker()
        self.t = 0.0

    def _rows(self):
        """This one world's state as the (1, ...) arrays `HandObjectScene` takes."""
        d = self.data
        return d.qpos[None], d.qvel[None], d.ctrl[None]

    def reset(self, q: np.ndarray, q_base: np.ndarray, object_pose: np.ndarray | None = None) -> None:
        """Start at joint angles ``q (dof,)``, base joints ``q_base (6,)`` and the object at ``object_pose``."""
        mujoco.mj_resetData(self.model, self.data)
        qpos, qvel, ctrl = self._rows()
        self.scene.place_hand(qpos, ctrl, np.concatenate([q, q_base])[None])
        if object_pose is not None:
            self._hold(object_pose)
        mujoco.mj_forward(self.model, self.data)
        self.tracker = self._new_tracker()
        self.t = 0.0

    def _new_tracker(self):
        return new_tracker(self.scene, self.mode, self.track_task)

    def _hold(self, pose: np.ndarray) -> None:
        """Put the object on ``pose`` (7,) with zero velocity (free joint), or its slide at the projected opening."""
        qpos, qvel, _ = self._rows()
        self.scene.hold(qpos, qvel, self.scene.object_q(pose)[None])

    def step(self, q_target: np.ndarray, q_base_target: np.ndarray, dt: float,
             object_pose: np.ndarray | None = None) -> ContactState:
        """Advance ``dt`` [s] towards the targets; ``object_pose`` (7,) is the tracked (or reference) pose."""
        start = time.perf_counter()
        held = is_held(self.mode, self.t, self.guide_after)
        if held and object_pose is None:
            raise T2RError(f"{self.mode} reconstruction needs the object pose every frame")
        model, data, scene = self.model, self.data, self.scene
        # the scene's set_targets for this one world: hand joints clipped to their limits (np.clip's arithmetic)
        target = np.minimum(np.maximum(np.concatenate([q_target, q_base_target]), scene.lower), scene.upper)
        data.ctrl[scene.actuators] = target
        substeps = substeps_of(dt, model.opt.timestep)
        step = mujoco.mj_step
        if held:
            hold = scene.hold_q(object_pose)  # once per frame, not per substep
            object_qpos, object_qvel = self._object_qpos, self._object_qvel
            for _ in range(substeps):
                object_qpos[:] = hold
                object_qvel[:] = 0.0
                step(model, data)
            object_qpos[:] = hold
            object_qvel[:] = 0.0
            mujoco.mj_fwdPosition(model, data)
            mujoco.mj_sensorPos(model, data)
        else:
            for _ in range(substeps):
                step(model, data)
        forces = self.scene.region_forces(data.sensordata[None])[0]
        self.t += substeps * self.model.opt.timestep
        if self.tracker is not None:
            self.tracker.update(self.model, self.data, self.t)
        body = self.scene.object_body
        pose = np.concatenate([self.data.xpos[body], self.data.xquat[body]])
        return ContactState(self.t, forces >= self.threshold, forces, pose, 1000 * (time.perf_counter() - start))

    def run(self, t: np.ndarray, q: np.ndarray, q_base: np.ndarray, object_pose: np.ndarray | None) -> Reconstruction:
        """A whole trajectory at the timestamps ``t (T,)``: targets ``q (T, dof)``, ``q_base (T, 6)``, poses (T, 7)."""
        T = len(t)
        check_poses(self.mode, object_pose)
        self.reset(q[0], q_base[0], None if object_pose is None else object_pose[0])
        K = len(self.hand.region_names)
        contact, forces = np.zeros((T, K), bool), np.zeros((T, K))
        poses, ms = np.zeros((T, 7)), np.zeros(T)
        dts = np.diff(t, prepend=t[0])
        for i in range(T):
            state = self.step(q[i], q_base[i], float(dts[i]) if i else self.model.opt.timestep,
                              None if object_pose is None else object_pose[i])
            contact[i], forces[i], poses[i], ms[i] = state.contact, state.forces, state.object_pose, state.compute_ms
        return reconstruction(t, contact, forces, poses, ms, self.scene.regions, self.mode, self.tracker)


# -- what `Reconstructor` and the batched `t2r_toolkit.sim.batch.BatchReconstructor` share -------------------------
def check_mode(mode: str, guide_after: float | None) -> None:
    """A known mode, and guided with its ``guide_after`` [s]."""
    if mode not in ("tracked", "free", "guided"):
        raise T2RError(f"reconstruction mode {mode!r}: expected tracked, free or guided")
    if mode == "guided" and guide_after is None:
        raise T2RError("guided reconstruction needs guide_after [s]")


def check_poses(mode: str, object_pose: np.ndarray | None) -> None:
    """A whole trajectory in tracked or guided mode needs the object's poses."""
    if object_pose is None and mode != "free":
        raise T2RError(f"{mode} reconstruction needs object poses")


def is_held(mode: str, t: float, guide_after: float | None) -> bool:
    """Whether a frame starting at ``t`` [s] holds the object on its pose (tracked; guided from ``guide_after``)."""
    return mode == "tracked" or (mode == "guided" and t >= guide_after)


def substeps_of(dt: float, timestep: float) -> int:
    """Physics steps of ``timestep`` [s] in a frame of ``dt`` [s] (at least one)."""
    return max(1, round(dt / timestep))


def new_tracker(scene: HandObjectScene, mode: str, track_task: bool):
    """The task's tracker, or None; in tracked mode without the checks a forced object makes meaningless."""
    if not track_task:
        return None
    return scene.instance.tracker(scene.model, hands=(ROBOT_PREFIX,), object_tracked=mode == "tracked")


def reconstruction(t: np.ndarray, contact: np.ndarray, forces: np.ndarray, poses: np.ndarray, ms: np.ndarray,
                   regions: tuple[str, ...], mode: str, tracker) -> Reconstruction:
    """The `Reconstruction` of a finished trajectory, with its tracker's score (None: no task metric)."""
    completion = failure = success = None
    details = {}
    if tracker is not None:
        completion, failure, details = tracker.completion(), tracker.failed(), tracker.details()
        success = tracker.success()
    return Reconstruction(np.asarray(t, float), contact, forces, poses, ms, regions, mode, completion, failure,
                          success, details)

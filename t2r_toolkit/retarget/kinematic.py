"""The kinematic reference as a streaming retargeter: guards -> low-pass -> mink IK -> `RobotTarget`."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import limit_pose_step
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.reference.guards import KeypointGuard
from t2r_toolkit.retarget.contract import Needs, Observation, RobotTarget, resolve_hand

if TYPE_CHECKING:  # the IK (mink) loads on first use, not when the plugin registers
    from t2r_toolkit.reference.options import RetargetOptions
    from t2r_toolkit.sim.objects import ObjectGeometry


class _LowPass:
    """First-order low-pass on keypoints (21, 3) and the wrist pose (7,), by timestamps."""

    def __init__(self, cutoff_hz: float):
        self.cutoff_hz = cutoff_hz
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._dt: float | None = None
        self._kp: np.ndarray | None = None
        self._wrist: np.ndarray | None = None

    def __call__(self, t: float, keypoints: np.ndarray, wrist: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
        if self.cutoff_hz <= 0:
            return keypoints, wrist
        if self._t is not None and math.isfinite(t) and t > self._t:
            self._dt = t - self._t
        if self._kp is None or self._dt is None:
            alpha = 1.0
        else:
            alpha = 1.0 - math.exp(-2 * math.pi * self.cutoff_hz * self._dt)
        self._t = t if math.isfinite(t) else self._t
        self._kp = keypoints.copy() if self._kp is None else self._kp + alpha * (keypoints - self._kp)
        if wrist is not None:
            wrist = np.asarray(wrist, float)
            if self._wrist is None:
                self._wrist = wrist.copy()
            else:
                quat = wrist[3:] if np.dot(wrist[3:], self._wrist[3:]) >= 0 else -wrist[3:]
                self._wrist[:3] += alpha * (wrist[:3] - self._wrist[:3])
                q = self._wrist[3:] + alpha * (quat - self._wrist[3:])
                self._wrist[3:] = q / np.linalg.norm(q)
            wrist = self._wrist.copy()
        return self._kp.copy(), wrist


REACQUIRE_ITERATIONS = 12
"""Solver iterations of the frame that re-acquires a hand, warm-started from the last solution (a cold start from
several seeds took 35-45 ms and then snapped the output by up to 2 rad)."""


class KinematicRetargeter:
    """The kinematic reference as a streaming retargeter: guards -> low-pass -> mink IK -> `RobotTarget`.

    ``obstacle``: an object model (MjSpec or MJCF path; its first body is the object frame) that the hand must not
    penetrate when ``push`` is given the object's pose; ``fixtures``: the scene's static geoms (an MjSpec whose first
    body is at the world frame: the table, a board, a cabinet) that the whole hand keeps
    `RetargetOptions.fixture_clearance_m` clear of."""

    def __init__(self, hand: HandSpec | str, options: RetargetOptions | None = None, *, obstacle=None,
                 fixtures=None):
        from t2r_toolkit.reference.ik import KinematicReference

        self.spec = resolve_hand(hand)
        self.reference = KinematicReference(self.spec, options, obstacle=obstacle, fixtures=fixtures)
        self.options = opt = self.reference.options
        self.free = opt.wrist == "free"
        self.guard = KeypointGuard(side=self.spec.side, used=self.reference.human_index.tolist(), jump_m=opt.jump_m,
                                   wrist_jump_m=opt.wrist_jump_m, max_held=opt.max_held, check_wrist=self.free,
                                   hand=f"{self.spec.name!r}")
        self.filter = _LowPass(opt.lowpass_cutoff_hz or 0.0)
        self.max_joint_step = opt.iterations * opt.max_step
        """[rad] the most a joint target moves in one frame: what a normal frame's iterations can move it."""
        self.max_base_step = (opt.max_base_step_m, opt.max_base_step_rad)
        """([m], [rad]) the most the base output (free wrist) moves and turns in one frame."""
        self.needs = Needs(object_pose=obstacle is not None, object_geometry=obstacle is not None)
        """With an obstacle: the object pose every tick (the hand avoids it; contact targets put tips on it)."""
        self.reset()

    @property
    def dof(self) -> int:
        return self.spec.dof

    @property
    def joint_names(self) -> list[str]:
        return list(self.spec.joints)

    def reset(self) -> None:
        """Forget the stream: the next frame is a cold start with the first-frame checks."""
        self.reference.reset()
        self.guard.reset()
        self.filter.reset()
        rest = self.reference.q_rest[self.reference.hand.qpos_adr].copy()
        self._last = RobotTarget(t=math.nan, q=rest, status="held", reason="no frame yet")
        self._started = False

    def push(self, obs: Observation) -> RobotTarget:
        """One observation (operator-frame keypoints, T_world_wrist, the object pose when built with an obstacle)
        -> one `RobotTarget`.

        Raises `KeypointError` on systematic input mistakes (units, frame, side); holds the last output on
        missing keypoints and jumps (see ``status``)."""
        t0 = time.perf_counter()
        frame = obs.hand
        wrist = np.asarray(frame.wrist, float) if self.free else None
        verdict = self.guard.check(frame.keypoints, wrist, side=frame.side)
        if not verdict.accept:
            last = self._last
            return replace(last, t=frame.t, status=verdict.status, reason=verdict.reason, flags=(), error_m=math.nan,
                           timing={"total_ms": 1e3 * (time.perf_counter() - t0), "ik_ms": 0.0, "iterations": 0})
        iterations = None
        if verdict.status == "reacquired":  # warm from the last solution, more iterations; the output catches up
            self.filter.reset()
            iterations = REACQUIRE_ITERATIONS
        keypoints, wrist = self.filter(frame.t, np.asarray(frame.keypoints, float), wrist)
        pose = obs.object_pose
        if pose is not None and not self.needs.object_pose:
            raise T2RError("push() got an object pose but the retargeter has no object model: "
                           "build it with obstacle=... (an MJCF or MjSpec of the object)")
        if pose is not None and not np.all(np.isfinite(pose)):
            pose = None
        step = self.reference.step(keypoints, wrist if self.free else np.asarray(frame.wrist, float), pose,
                                   iterations=iterations)
        q, q_base, base_pose = step.q, step.q_base, step.base_pose
        if self._started:  # never more than a normal frame's step, also after a hold or a re-acquisition
            bound = self.max_joint_step
            q = self._last.q + np.minimum(np.maximum(q - self._last.q, -bound), bound)
            if base_pose is not None and self._last.base_pose is not None:
                limited = limit_pose_step(self._last.base_pose, base_pose, *self.max_base_step)
                if limited is not None:
                    q_base, base_pose = self.reference.base_output(limited, self._last.q_base)
        flags = tuple(f"pinch:{finger}" for finger, w in step.pinch.items() if w >= 0.5)
        flags += tuple(f"contact:{finger}" for finger, w in step.contact.items() if w >= 0.5)
        if step.collision_rows:
            flags += ("collision",)
        self._started = True
        target = RobotTarget(t=frame.t, q=q, base_pose=base_pose, q_base=q_base,
                             timing={"total_ms": 1e3 * (time.perf_counter() - t0), "ik_ms": step.ik_ms,
                                     "iterations": step.iterations},
                             status=verdict.status, reason=verdict.reason, flags=flags, error_m=step.error_m)
        self._last = target
        return target


def build_kinematic(spec: HandSpec, *, argument: str | None = None, geometry: ObjectGeometry | None = None
                    ) -> KinematicRetargeter:
    """``kinematic``: the kinematic reference of the hand motion alone."""
    return KinematicRetargeter(spec)


def build_contact(spec: HandSpec, *, argument: str | None = None, geometry: ObjectGeometry | None = None
                  ) -> KinematicRetargeter:
    """``kinematic:contact``, the object-aware kinematic reference: fingertips the human holds on the object are put
    on it (`RetargetOptions.contact_targets`), the rest of the hand keeps clear of the object and of the scene's
    fixtures (the table); it needs the object's geometry and its pose every tick."""
    from t2r_toolkit.reference.options import OBJECT_AWARE

    if geometry is None:
        raise T2RError("kinematic:contact needs the object's geometry (the task's object)")
    return KinematicRetargeter(spec, OBJECT_AWARE, obstacle=geometry.mjspec(), fixtures=geometry.fixtures())

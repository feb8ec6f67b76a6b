"""Retargeters: human hand motion -> robot joint targets, frame by frame (streaming) or over a whole demonstration.

    retargeter = KinematicRetargeter("leap")              # or get_plugins()["retargeters"].get("kinematic")
    target = retargeter.push(hand_frame)                  # RobotTarget: q, base_pose, timing, status
    result = retarget_demo(read_demo("grasp.mcap"), "leap")   # RetargetResult: (T, dof) q, (T, 7) base poses, ...

The kinematic retargeter is the mink IK of `t2r_toolkit.reference` behind the input guards of
`t2r_toolkit.keypoint_checks` and a first-order low-pass on its targets (keypoints and wrist pose, so the output
stays inside the limits and collision-free). A learned student implements the same `Retargeter` protocol.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.hookspecs import hookimpl
from t2r_toolkit.keypoint_checks import KeypointError, KeypointGuard, Status, check_keypoints, check_shape
from t2r_toolkit.types import HandMotionFrame, ObjectPoseFrame

if TYPE_CHECKING:  # the IK (mink) loads on first use, not when the plugin registers
    from t2r_toolkit.reference import RetargetOptions

Progress = Callable[[int, int], None]
"""``progress(done, total)``, called while a batch runs."""


@dataclass(frozen=True)
class RobotTarget:
    """What a retargeter outputs for one frame of human motion."""

    t: float
    """[s] the input frame's time."""
    q: np.ndarray
    """(dof,) [rad] joint targets in the hand file's joint order, always inside the joint limits."""
    base_pose: np.ndarray | None = None
    """(7,) world pose of the base body [x y z qw qx qy qz] (free wrist), None with a fixed wrist."""
    q_base: np.ndarray | None = None
    """(6,) floating-base joint targets (slides x y z [m], hinges x y z [rad]) with a free wrist."""
    timing: Mapping[str, float] = field(default_factory=dict)
    """``total_ms`` (the whole push), ``ik_ms`` (targets + solve), ``iterations``."""
    status: Status = "ok"
    """ok | held (the last output repeated) | rejected (held too long) | reacquired (accepted after a jump)."""
    reason: str | None = None
    """Why the frame was held, rejected or re-acquired."""
    flags: tuple[str, ...] = ()
    """``pinch:FINGER`` (a pinch projection is active), ``collision`` (a collision limit was active)."""
    error_m: float = math.nan
    """[m] largest distance between a keypoint frame and its target after the solve (NaN when held)."""

    @property
    def held(self) -> bool:
        return self.status in ("held", "rejected")


@runtime_checkable
class Retargeter(Protocol):
    """Streaming retargeter of one hand: one `RobotTarget` per pushed frame."""

    spec: HandSpec

    def push(self, frame: HandMotionFrame, object_pose: np.ndarray | ObjectPoseFrame | None = None) -> RobotTarget:
        ...

    def reset(self) -> None:
        ...


def resolve_hand(hand: HandSpec | str) -> HandSpec:
    """A hand spec, or a registered hand's by name or alias."""
    if isinstance(hand, HandSpec):
        return hand
    from t2r_toolkit.plugins import get_plugins

    return get_plugins().hands.get(hand)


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


class KinematicRetargeter:
    """The kinematic reference as a streaming retargeter: guards -> low-pass -> mink IK -> `RobotTarget`.

    ``obstacle``: an object model (MjSpec or MJCF path; its first body is the object frame) that the hand must not
    penetrate when ``push`` is given the object's pose."""

    def __init__(self, hand: HandSpec | str, options: RetargetOptions | None = None, *, obstacle=None):
        from t2r_toolkit.reference import KinematicReference

        self.spec = resolve_hand(hand)
        self.reference = KinematicReference(self.spec, options, obstacle=obstacle)
        self.options = opt = self.reference.options
        self.free = opt.wrist == "free"
        self.guard = KeypointGuard(side=self.spec.side, used=self.reference.human_index.tolist(), jump_m=opt.jump_m,
                                   wrist_jump_m=opt.wrist_jump_m, max_held=opt.max_held, check_wrist=self.free,
                                   hand=f"{self.spec.name!r}")
        self.filter = _LowPass(opt.lowpass_cutoff_hz or 0.0)
        self.has_object = obstacle is not None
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

    def push(self, frame: HandMotionFrame, object_pose: np.ndarray | ObjectPoseFrame | None = None) -> RobotTarget:
        """One frame of hand motion (operator-frame keypoints, T_world_wrist) -> one `RobotTarget`.

        Raises `KeypointError` on systematic input mistakes (units, frame, side); holds the last output on
        missing keypoints and jumps (see ``status``)."""
        t0 = time.perf_counter()
        wrist = np.asarray(frame.wrist, float) if self.free else None
        verdict = self.guard.check(frame.keypoints, wrist, side=frame.side)
        if not verdict.accept:
            last = self._last
            return replace(last, t=frame.t, status=verdict.status, reason=verdict.reason, flags=(), error_m=math.nan,
                           timing={"total_ms": 1e3 * (time.perf_counter() - t0), "ik_ms": 0.0, "iterations": 0})
        if verdict.status == "reacquired":
            self.filter.reset()
            self.reference.cold_start()
        keypoints, wrist = self.filter(frame.t, np.asarray(frame.keypoints, float), wrist)
        pose = object_pose.pose if isinstance(object_pose, ObjectPoseFrame) else object_pose
        if pose is not None and not self.has_object:
            raise T2RError("push() got an object pose but the retargeter has no object model: "
                           "build it with obstacle=... (an MJCF or MjSpec of the object)")
        if pose is not None and not np.all(np.isfinite(pose)):
            pose = None
        step = self.reference.step(keypoints, wrist if self.free else np.asarray(frame.wrist, float), pose)
        flags = tuple(f"pinch:{finger}" for finger, w in step.pinch.items() if w >= 0.5)
        flags += tuple(f"contact:{finger}" for finger, w in step.contact.items() if w >= 0.5)
        if step.collision_rows:
            flags += ("collision",)
        target = RobotTarget(t=frame.t, q=step.q, base_pose=step.base_pose, q_base=step.q_base,
                             timing={"total_ms": 1e3 * (time.perf_counter() - t0), "ik_ms": step.ik_ms,
                                     "iterations": step.iterations},
                             status=verdict.status, reason=verdict.reason, flags=flags, error_m=step.error_m)
        self._last = target
        return target


# -- batch ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RetargetResult:
    """A whole retargeted sequence (T frames)."""

    hand: str
    joints: tuple[str, ...]
    t: np.ndarray
    """(T,) [s]"""
    q: np.ndarray
    """(T, dof) [rad] in ``joints`` order."""
    base_pose: np.ndarray | None
    """(T, 7) world poses of the base body (free wrist) or None."""
    q_base: np.ndarray | None
    """(T, 6) floating-base joint targets (free wrist) or None."""
    status: np.ndarray
    """(T,) str: ok | held | rejected | reacquired."""
    reasons: tuple[str | None, ...]
    error_m: np.ndarray
    """(T,) [m] keypoint error after each solve (NaN where held)."""
    ms: np.ndarray
    """(T,) [ms] time per frame."""

    @property
    def held(self) -> np.ndarray:
        return np.isin(self.status, ("held", "rejected"))

    def counts(self) -> dict[str, int]:
        values, counts = np.unique(self.status, return_counts=True)
        return {str(v): int(c) for v, c in zip(values, counts)}

    def save(self, path: str | Path) -> Path:
        """``.npy``: the (T, dof) joint targets only; ``.npz``: every array (q, base_pose, q_base, t, status, held,
        error_m, ms, joints)."""
        path = Path(path)
        if path.suffix == ".npy":
            np.save(path, self.q)
        elif path.suffix == ".npz":
            arrays = {"q": self.q, "t": self.t, "status": self.status.astype(str), "held": self.held,
                      "error_m": self.error_m, "ms": self.ms, "joints": np.array(self.joints)}
            if self.base_pose is not None:
                arrays["base_pose"], arrays["q_base"] = self.base_pose, self.q_base
            np.savez(path, **arrays)
        else:
            raise T2RError(f"{path}: unknown output type {path.suffix!r}; expected .npy (joint targets) or .npz (all)")
        return path


def retarget_keypoints(hand: HandSpec | str, keypoints: np.ndarray, *, wrist: np.ndarray | None = None,
                       t: np.ndarray | None = None, rate_hz: float = 30.0, options: RetargetOptions | None = None,
                       object_poses: np.ndarray | None = None, obstacle=None, side: str | None = None,
                       source: str = "keypoints", fix_hint: str = "", progress: Progress | None = None) -> RetargetResult:
    """Retarget a (T, 21, 3) keypoint sequence (operator frame, metres). ``wrist`` (T, 7) T_world_wrist makes the
    wrist free (without it the wrist is fixed); ``t`` (T,) [s] defaults to ``k / rate_hz``; ``object_poses``
    (T, 7) with ``obstacle`` keeps the hand out of the object. Systematic mistakes raise before any frame runs."""
    from t2r_toolkit.reference import RetargetOptions

    spec = resolve_hand(hand)
    kp = check_shape(keypoints, source=source, frames=True)
    T = len(kp)
    if T == 0:
        raise KeypointError(f"{source}: no frames")
    options = options or RetargetOptions()
    if wrist is None:
        options = replace(options, wrist="fixed")
    else:
        wrist = np.asarray(wrist, float)
        if wrist.shape != (T, 7):
            raise KeypointError(f"wrist poses: expected shape ({T}, 7) [x y z qw qx qy qz] to match the {T} "
                                f"keypoint frames, got {wrist.shape}")
    t = np.arange(T) / rate_hz if t is None else np.asarray(t, float)
    retargeter = KinematicRetargeter(spec, options, obstacle=obstacle)
    used = retargeter.guard.used
    valid = np.isfinite(kp[:, used]).all(axis=(1, 2))
    if not valid.any():
        raise KeypointError(f"{source}: no frame has the keypoints {spec.name!r} needs ({', '.join(map(str, used))}): "
                            "NaN in every frame")
    # the systematic checks on a typical frame, before any work
    check_keypoints(kp[np.nonzero(valid)[0][valid.sum() // 2]], spec.side, source=source, hand=f"{spec.name!r}",
                    fix_hint=fix_hint)
    dof = spec.dof
    q = np.zeros((T, dof))
    free = retargeter.free
    base_pose = np.full((T, 7), np.nan) if free else None
    q_base = np.full((T, 6), np.nan) if free else None
    status = np.empty(T, dtype=object)
    reasons: list[str | None] = []
    error = np.full(T, np.nan)
    ms = np.zeros(T)
    identity = np.array([0.0, 0, 0, 1, 0, 0, 0])
    step = max(1, T // 100)
    for k in range(T):
        frame = HandMotionFrame(t_device=float(t[k]), t_host=float(t[k]), wrist=identity if wrist is None else wrist[k],
                                keypoints=kp[k], side=side or spec.side)
        target = retargeter.push(frame, None if object_poses is None else object_poses[k])
        q[k] = target.q
        if free and target.base_pose is not None:
            base_pose[k], q_base[k] = target.base_pose, target.q_base
        status[k] = target.status
        reasons.append(target.reason)
        error[k] = target.error_m
        ms[k] = target.timing.get("total_ms", 0.0)
        if progress is not None and (k % step == 0 or k == T - 1):
            progress(k + 1, T)
    return RetargetResult(hand=spec.name, joints=tuple(spec.joints), t=t, q=q, base_pose=base_pose, q_base=q_base,
                          status=status.astype(str), reasons=tuple(reasons), error_m=error, ms=ms)


def _interp_poses(t_src: np.ndarray, poses: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 7) poses resampled at times ``t`` (linear position, slerp rotation, held at the ends)."""
    from t2r_toolkit.demo import slerp

    if len(t_src) == len(t) and np.allclose(t_src, t):
        return poses.copy()
    idx = np.clip(np.searchsorted(t_src, t) - 1, 0, len(t_src) - 2) if len(t_src) > 1 else np.zeros(len(t), int)
    if len(t_src) == 1:
        return np.repeat(poses[:1], len(t), axis=0)
    t0, t1 = t_src[idx], t_src[idx + 1]
    alpha = np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
    out = np.empty((len(t), 7))
    out[:, :3] = poses[idx, :3] + alpha[:, None] * (poses[idx + 1, :3] - poses[idx, :3])
    out[:, 3:] = slerp(poses[idx, 3:], poses[idx + 1, 3:], alpha)
    return out


def retarget_demo(demo, hand: HandSpec | str, options: RetargetOptions | None = None, *, obstacle=None,
                  progress: Progress | None = None) -> RetargetResult:
    """Retarget a demonstration (a `Demo` or an MCAP path): its hand-motion streams of the hand's side
    (``/human/keypoints``, ``/human/wrist``), and ``/object/pose`` when ``obstacle`` is given."""
    from t2r_toolkit.demo import read_demo

    if not hasattr(demo, "streams"):
        demo = read_demo(demo)
    spec = resolve_hand(hand)
    topics = [s for s in demo.topics if s == "/human/keypoints" or s.startswith("/human/keypoints/")]
    if not topics:
        raise T2RError(f"{demo.path or 'demo'}: no hand motion (/human/keypoints); streams: {', '.join(demo.topics) or '(none)'}")
    sides = {topic: demo[topic].meta.get("side", spec.side) for topic in topics}
    chosen = [topic for topic in topics if sides[topic] == spec.side]
    if not chosen:
        found = ", ".join(f"{topic} ({side})" for topic, side in sides.items())
        raise KeypointError(f"{demo.path or 'demo'}: the hand motion is of the other hand ({found}) but "
                            f"{spec.name!r} is a {spec.side} hand: retarget to a hand file of the same side")
    kp_stream = demo[chosen[0]]
    order = np.argsort(kp_stream.t, kind="stable")
    t = kp_stream.t[order]
    keypoints = kp_stream.data[order].astype(float)
    wrist_topic = "/human/wrist" + chosen[0][len("/human/keypoints"):]
    wrist = None
    if wrist_topic in demo and len(demo[wrist_topic]) and (options is None or options.wrist == "free"):
        ws = demo[wrist_topic]
        o = np.argsort(ws.t, kind="stable")
        wrist = _interp_poses(ws.t[o], ws.data[o].astype(float), t)
    objects = None
    if obstacle is not None and "/object/pose" in demo and len(demo["/object/pose"]):
        ps = demo["/object/pose"]
        o = np.argsort(ps.t, kind="stable")
        objects = _interp_poses(ps.t[o], ps.data[o].astype(float), t)
        objects[(t < ps.t.min()) | (t > ps.t.max())] = np.nan  # no pose outside its recorded span
    return retarget_keypoints(spec, keypoints, wrist=wrist, t=t, options=options, object_poses=objects,
                              obstacle=obstacle, source=str(demo.path or "demo"), progress=progress)


def contact_retargeter(hand: HandSpec | str, *, obstacle) -> KinematicRetargeter:
    """The object-aware kinematic reference (``kinematic:contact``): fingertips the human holds on the object are
    put on it (`RetargetOptions.contact_targets`); ``push`` needs the object pose with every frame."""
    from t2r_toolkit.reference import OBJECT_AWARE

    return KinematicRetargeter(hand, OBJECT_AWARE, obstacle=obstacle)


contact_retargeter.needs_object = True
"""A retargeter factory with this attribute is called ``factory(spec, obstacle=object MjSpec)`` and pushed
``(frame, object_pose)``; others are called ``factory(spec)`` and pushed ``frame``."""


@hookimpl
def t2r_retargeters(register):
    register("kinematic", KinematicRetargeter)
    register("kinematic:contact", contact_retargeter)

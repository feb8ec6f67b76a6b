"""Retarget a whole keypoint sequence or demonstration offline (`RetargetResult`)."""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.reference.guards import KeypointError, check_keypoints, check_shape
from t2r_toolkit.types import HandMotionFrame

if TYPE_CHECKING:  # the IK (mink) loads on first use, not when the plugin registers
    from t2r_toolkit.demo.prepare import PreparedDemo
    from t2r_toolkit.reference.options import RetargetOptions
from t2r_toolkit.geometry import interp_poses
from t2r_toolkit.retarget.contract import (
    Observation,
    OfflineRetargeter,
    Progress,
    Retargeter,
    RetargetResult,
    resolve_hand,
)
from t2r_toolkit.retarget.kinematic import KinematicRetargeter


def retarget_keypoints(hand: HandSpec | str, keypoints: np.ndarray, *, wrist: np.ndarray | None = None,
                       t: np.ndarray | None = None, rate_hz: float = 30.0, options: RetargetOptions | None = None,
                       object_poses: np.ndarray | None = None, obstacle=None, side: str | None = None,
                       source: str = "keypoints", fix_hint: str = "", progress: Progress | None = None) -> RetargetResult:
    """Retarget a (T, 21, 3) keypoint sequence (operator frame, metres). ``wrist`` (T, 7) T_world_wrist makes the
    wrist free (without it the wrist is fixed); ``t`` (T,) [s] defaults to ``k / rate_hz``; ``object_poses``
    (T, 7) with ``obstacle`` keeps the hand out of the object. Systematic mistakes raise before any frame runs."""
    from t2r_toolkit.reference.options import RetargetOptions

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
    identity = np.array([0.0, 0, 0, 1, 0, 0, 0])
    wrist = np.repeat(identity[None], T, axis=0) if wrist is None else wrist
    return stream_retargeter(retargeter, t, kp, wrist, object_poses=object_poses, side=side, progress=progress)


def stream_retargeter(retargeter: Retargeter, t: np.ndarray, keypoints: np.ndarray, wrist: np.ndarray, *,
                      object_poses: np.ndarray | None = None, touch: np.ndarray | None = None, side: str | None = None,
                      progress: Progress | None = None) -> RetargetResult:
    """Push a sequence through a streaming retargeter, one `Observation` per frame carrying what its `Needs` ask
    for: ``t`` (T,) [s], ``keypoints`` (T, 21, 3), ``wrist`` (T, 7), ``object_poses`` (T, 7) (a NaN row: not tracked
    at that frame), ``touch`` (T, K) bool on the hand's regions."""
    spec, needs = retargeter.spec, retargeter.needs
    for what, given in (("object_pose", object_poses), ("human_touch", touch)):
        if getattr(needs, what) and given is None:
            raise T2RError(f"retargeter for {spec.name!r} needs {what.replace('_', ' ')} every frame")
    T, dof = len(t), spec.dof
    q = np.zeros((T, dof))
    base_pose, q_base = np.full((T, 7), np.nan), np.full((T, 6), np.nan)
    status = np.empty(T, dtype=object)
    reasons: list[str | None] = []
    error, ms = np.full(T, np.nan), np.zeros(T)
    history: deque[Observation] = deque(maxlen=needs.history)
    step = max(1, T // 100)
    for k in range(T):
        frame = HandMotionFrame(t_device=float(t[k]), t_host=float(t[k]), wrist=wrist[k], keypoints=keypoints[k],
                                side=side or spec.side)
        obs = Observation(t=float(t[k]), hand=frame,
                          object_pose=object_poses[k] if needs.object_pose and object_poses is not None else None,
                          touch=touch[k] if needs.human_touch else None)
        if needs.history > 1:
            history.append(obs)
            obs = replace(obs, history=tuple(history))
        target = retargeter.push(obs)
        q[k] = target.q
        if target.base_pose is not None:
            base_pose[k], q_base[k] = target.base_pose, target.q_base
        status[k] = target.status
        reasons.append(target.reason)
        error[k] = target.error_m
        ms[k] = target.timing.get("total_ms", 0.0)
        if progress is not None and (k % step == 0 or k == T - 1):
            progress(k + 1, T)
    free = not np.isnan(base_pose).all()
    return RetargetResult(hand=spec.name, joints=tuple(spec.joints), t=np.asarray(t, float), q=q,
                          base_pose=base_pose if free else None, q_base=q_base if free else None,
                          status=status.astype(str), reasons=tuple(reasons), error_m=error, ms=ms)


def run_retargeter(retargeter: Retargeter | OfflineRetargeter, demo: PreparedDemo, *,
                   progress: Progress | None = None) -> RetargetResult:
    """Any registered retargeter over a prepared demonstration: streamed frame by frame, or given the whole of it
    when it needs the future (a teacher)."""
    if retargeter.needs.future:
        return retargeter.retarget_prepared(demo, progress=progress)
    touch = demo.touch_on(retargeter.spec) if retargeter.needs.human_touch else None
    return stream_retargeter(retargeter, demo.t, demo.keypoints, demo.wrist,
                             object_poses=demo.object_pose if retargeter.needs.object_pose else None, touch=touch,
                             progress=progress)


def retarget_demo(demo, hand: HandSpec | str, options: RetargetOptions | None = None, *, obstacle=None,
                  progress: Progress | None = None) -> RetargetResult:
    """Retarget a demonstration (a `Demo` or an MCAP path): its hand-motion streams of the hand's side
    (``/human/keypoints``, ``/human/wrist``), and ``/object/pose`` when ``obstacle`` is given."""
    from t2r_toolkit.demo.reader import read_demo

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
        wrist = interp_poses(ws.t[o], ws.data[o].astype(float), t)
    objects = None
    if obstacle is not None and "/object/pose" in demo and len(demo["/object/pose"]):
        ps = demo["/object/pose"]
        o = np.argsort(ps.t, kind="stable")
        objects = interp_poses(ps.t[o], ps.data[o].astype(float), t)
        objects[(t < ps.t.min()) | (t > ps.t.max())] = np.nan  # no pose outside its recorded span
    return retarget_keypoints(spec, keypoints, wrist=wrist, t=t, options=options, object_poses=objects,
                              obstacle=obstacle, source=str(demo.path or "demo"), progress=progress)

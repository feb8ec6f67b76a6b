"""Re-acquisition on a noisy keypoint stream: the output never steps more than a normal frame allows (also after a
hold or a tracker re-lock), re-locks are accepted within a few frames from a warm start, and only unusable input is
held."""

from __future__ import annotations

import numpy as np

from t2r_toolkit.reference.options import RetargetOptions
from t2r_toolkit.retarget.contract import Observation
from t2r_toolkit.retarget.kinematic import REACQUIRE_ITERATIONS, KinematicRetargeter
from t2r_toolkit.types import HandMotionFrame
from tests.test_reference import human_keypoints

RELOCKS = (200, 420)
"""Frames at which the tracker re-locks 0.2 m away (the wrist jumps and stays)."""


def noisy_stream(T: int = 600, seed: int = 0):
    """A hand curling and opening at 30 Hz with MediaPipe-like trouble: 4 mm per-keypoint jitter, one-frame finger
    outliers of 3-8 cm, dropout bursts of 3-9 frames (NaN), and two tracker re-locks that move the wrist 0.2 m."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / 30
    keypoints, wrists, outliers = np.zeros((T, 21, 3)), np.zeros((T, 7)), []
    offset = np.zeros(3)
    drops = []
    for k in range(T):
        kp = human_keypoints(tuple(0.5 + 0.45 * np.sin(2 * np.pi * t[k] / 3.0 + np.arange(5))))
        kp[1:] += rng.normal(0, 0.004, (20, 3))
        u = rng.random()
        if u < 0.03:
            shift = rng.uniform(0.03, 0.08) * rng.normal(size=3) / np.sqrt(3)
            kp[8] += shift
            outliers.append((k, float(np.linalg.norm(shift))))
        elif u < 0.05:
            drops.append((k, int(rng.integers(3, 10))))
        if k in RELOCKS:
            offset = offset + 0.2 * np.array([0.6, -0.8, 0.0])
        keypoints[k] = kp
        wrists[k] = [0.3 + 0.05 * np.sin(t[k]) + offset[0], offset[1], 0.25 + 0.03 * np.cos(t[k]) + offset[2], 1, 0, 0, 0]
    for k, n in drops:
        keypoints[k:k + n] = np.nan
    return t, keypoints, wrists, outliers


def test_a_noisy_stream_never_steps_past_the_frame_bound_and_relocks_quickly():
    t, keypoints, wrists, outliers = noisy_stream()
    r = KinematicRetargeter("leap", RetargetOptions(wrist="free"))
    bound = r.max_joint_step
    assert bound == r.options.iterations * r.options.max_step
    out = [r.push(Observation(float(t[k]), HandMotionFrame(t_device=t[k], t_host=t[k], wrist=wrists[k],
                                                          keypoints=keypoints[k]))) for k in range(len(t))]
    q = np.array([o.q for o in out])
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)
    assert steps.max() <= bound + 1e-9
    status = np.array([o.status for o in out])
    missing = np.isnan(keypoints).any(axis=(1, 2))
    # held: every frame without keypoints, the re-locks' two confirmation frames, and the outliers beyond the bound
    held = np.isin(status, ("held", "rejected"))
    assert held[missing].all()
    far = [k for k, size in outliers if size > r.options.jump_m + 0.01 and not missing[k]]
    assert held[far].all()
    assert int((held & ~missing).sum()) <= 2 * len(RELOCKS) + len([k for k, s in outliers if s > r.options.jump_m])
    relocked = np.flatnonzero(status == "reacquired")
    assert len(relocked) == len(RELOCKS)
    for k, lock in zip(relocked, RELOCKS):
        assert lock < k <= lock + 2 + missing[lock:lock + 12].sum()  # within the confirmation frames (and a dropout)
        assert out[k].timing["iterations"] <= REACQUIRE_ITERATIONS  # a warm start, not a many-seed cold start


def test_a_one_frame_outlier_is_held_once_and_not_taken_as_a_relock():
    r = KinematicRetargeter("leap", RetargetOptions(wrist="fixed"))
    kp = human_keypoints((0.3,) * 5)
    outlier = kp.copy()
    outlier[8] += [0.0, 0.09, 0.0]

    def push(points, k):
        return r.push(Observation(k / 30, HandMotionFrame(t_device=k / 30, t_host=k / 30,
                                                          wrist=np.array([0.0, 0, 0, 1, 0, 0, 0]), keypoints=points)))

    statuses = [push(p, k).status for k, p in enumerate([kp, kp, outlier, kp, kp])]
    assert statuses == ["ok", "ok", "held", "ok", "ok"]


def test_after_a_dropout_the_hand_may_have_moved_further():
    """A 10-frame dropout during which the hand closed is not a jump: the bound grows with the missing frames."""
    r = KinematicRetargeter("leap", RetargetOptions(wrist="fixed"))
    lost = np.full((21, 3), np.nan)
    frames = [human_keypoints((0.1,) * 5)] + [lost] * 10 + [human_keypoints((0.9,) * 5)]
    statuses = [r.push(Observation(k / 30, HandMotionFrame(t_device=k / 30, t_host=k / 30,
                                                           wrist=np.array([0.0, 0, 0, 1, 0, 0, 0]), keypoints=p))).status
                for k, p in enumerate(frames)]
    assert statuses[-1] == "ok" and statuses[1:-1] == ["held"] * 10

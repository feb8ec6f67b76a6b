"""Re-acquisition on a noisy keypoint stream: the output never steps more than a normal frame allows (also after a
hold or a tracker re-lock), re-locks are accepted within a few frames from a warm start, and only unusable input is
held."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from t2r_toolkit.geometry import pose_to_matrix, quat_angle
from t2r_toolkit.reference.options import RetargetOptions
from t2r_toolkit.retarget.contract import Observation
from t2r_toolkit.retarget.kinematic import REACQUIRE_ITERATIONS, KinematicRetargeter
from t2r_toolkit.types import HandMotionFrame
from tests.test_reference import human_keypoints

RELOCKS = (200, 420)
"""Frames at which the tracker re-locks 0.2 m away and turned by 0.6 rad (the wrist jumps and stays)."""
RELOCK_TURN_RAD = 0.6


def noisy_stream(T: int = 600, seed: int = 0):
    """A hand curling and opening at 30 Hz with MediaPipe-like trouble: 4 mm per-keypoint jitter, one-frame finger
    outliers of 3-8 cm, dropout bursts of 3-9 frames (NaN), and two tracker re-locks that move the wrist 0.2 m and
    turn it by 0.6 rad."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / 30
    keypoints, wrists, outliers = np.zeros((T, 21, 3)), np.zeros((T, 7)), []
    offset, turn = np.zeros(3), 0.0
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
            turn += RELOCK_TURN_RAD
        keypoints[k] = kp
        wrists[k] = [0.3 + 0.05 * np.sin(t[k]) + offset[0], offset[1], 0.25 + 0.03 * np.cos(t[k]) + offset[2],
                     np.cos(turn / 2), 0, 0, np.sin(turn / 2)]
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
    # the base (wrist) output too: it moves and turns at most one frame's bound, and catches up after a re-lock
    move_m, turn_rad = base_steps(np.array([o.base_pose for o in out]))
    assert move_m.max() <= r.max_base_step[0] + 1e-9 and turn_rad.max() <= r.max_base_step[1] + 1e-9
    assert move_m.max() > 0.9 * r.max_base_step[0] and turn_rad.max() > 0.9 * r.max_base_step[1]  # the bound acted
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
        # caught up with the wrist a few frames later: 0.2 m and 0.6 rad at 0.05 m a frame, plus any held frames
        later = k + 6 + held[k:k + 6].sum()
        want = pose_to_matrix(wrists[later]) @ r.reference.T_wrist_base
        assert np.linalg.norm(out[later].base_pose[:3] - want[:3, 3]) < 0.005


def base_steps(base_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame moves [m] and turns [rad] of base poses (T, 7)."""
    return (np.linalg.norm(np.diff(base_pose[:, :3], axis=0), axis=1),
            quat_angle(base_pose[1:, 3:], base_pose[:-1, 3:]))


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


COLD_START_MS = 15.0
"""Median CPU time of a cold start allowed here: the goal is 5 ms (an idle core: ~2.5 ms); the bound leaves room for a
loaded 2-core machine, where the old many-seed cold start took 35-115 ms. CPU time (the thread's), because a
loaded machine deschedules a process for tens of milliseconds of wall time at random."""


def test_a_fast_cold_start_costs_a_few_warm_frames():
    """With ``cold_start="fast"`` the first frame after a reset (a new stream) is seeded from a table and solved in a
    few iterations: its median over several cold starts is a handful of warm frames, not the 40-100 of the search."""
    t, keypoints, wrists, _ = noisy_stream(T=240, seed=3)
    usable = [k for k in range(len(t)) if np.isfinite(keypoints[k]).all()]
    r = KinematicRetargeter("leap", RetargetOptions(wrist="free", cold_start="fast"))

    def push(k) -> float:
        start = time.thread_time()
        r.push(Observation(float(t[k]), HandMotionFrame(t_device=t[k], t_host=t[k], wrist=wrists[k],
                                                        keypoints=keypoints[k])))
        return 1e3 * (time.thread_time() - start)

    cold, warm = [], []
    for start in usable[:200:25]:  # 8 cold starts, each followed by 10 warm frames
        r.reset()
        cold.append(push(start))
        warm += [push(k) for k in range(start + 1, start + 11) if k in usable]
    assert len(cold) == 8
    assert np.median(cold) < COLD_START_MS, (np.round(cold, 1), np.median(warm))
    assert np.median(cold) < 12 * np.median(warm), (np.round(cold, 1), np.median(warm))


def test_a_fast_cold_start_that_would_penetrate_is_solved_by_the_search(monkeypatch):
    """Where the table's seed puts fingers into each other and the fast solve leaves them penetrating (frame 300 of
    the human hand's random motion 1: LEAP's fingers 5.6 mm deep), the default cold start solves the frame again
    with the search from the same start: the output is the search's, not penetrating."""
    from t2r_toolkit.hands.model import build_hand
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.reference import solver
    from t2r_toolkit.reference.collision import collision_groups, penetration_depths
    from t2r_toolkit.synth.human.hand import random_motion

    keypoints = random_motion(1, 301)[300]
    frame = HandMotionFrame(t_device=10.0, t_host=10.0, wrist=np.array([0, 0, 0, 1.0, 0, 0, 0]), keypoints=keypoints)
    searched = []
    search = solver.LevenbergMarquardt._search_cold_solve
    monkeypatch.setattr(solver.LevenbergMarquardt, "_search_cold_solve",
                        lambda self, targets: searched.append(1) or search(self, targets))
    q = {mode: KinematicRetargeter("leap", RetargetOptions(cold_start=mode)).push(Observation(10.0, frame)).q
         for mode in ("fast", "search")}
    assert searched == [1, 1]  # the fast cold start fell back, then the search mode searched
    assert np.array_equal(q["fast"], q["search"])
    hand = build_hand(get_plugins().hands.get("leap"))
    data = mujoco.MjData(hand.model)
    hand.set_q(data, q["fast"])
    mujoco.mj_kinematics(hand.model, data)
    pairs = collision_groups(hand.model, hand.base_body_id).pairs("all")
    assert penetration_depths(hand.model, data, pairs).max() < solver.COLD_PENETRATION_M


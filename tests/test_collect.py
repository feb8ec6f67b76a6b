"""``t2r collect``: the live loop headless on a replayed pick, checked against an offline reconstruction.

The source is a scripted pick written here (the hand descends over the cube, closes and lifts it; the glove's
palm and fingertip regions load on a schedule), replayed in real time through ``replay:``, so that the robot
hands really touch the object and the human's touch partly agrees with them.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from t2r_toolkit.collect import CollectOptions, Collector
from t2r_toolkit.demo.format import DemoWriter
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.sensors.base import Driver
from t2r_toolkit.sim.reconstruct import Reconstructor
from t2r_toolkit.tasks.base import get_task
from t2r_toolkit.types import HandMotionFrame, ObjectPoseFrame, TaxelFrame

REPO = Path(__file__).resolve().parents[1]
TOUCH = {"P1": 1.3, "P2": 1.3, "T1": 2.2, "T2": 2.2, "T3": 2.2}
"""[s] when the scripted human starts touching each region."""


def scripted_pick(path: Path, seconds: float = 4.0, rate: float = 60.0, pose_rate: float = 30.0, seed: int = 0,
                  thresholds: bool = True) -> Path:
    """Write a pick demonstration: hand motion and glove at ``rate``, object poses at ``pose_rate`` [Hz];
    ``thresholds`` False leaves the glove's thresholds out of the metadata (collect then calibrates live)."""
    from t2r_toolkit.geometry import quat_from_matrix
    from t2r_toolkit.sim.scene import new_scene
    from t2r_toolkit.synth.human import GRASPS, build_human_hand

    inst = get_task("pick").build(new_scene(), object="cube", seed=seed)
    layout = get_plugins()["tactile_layouts"].get("juqiao_right")
    model, hand = build_human_hand()
    data = mujoco.MjData(model)
    style = GRASPS["power"]
    R = np.column_stack([[0, 0, -1], [0, 1, 0], [1, 0, 0]]).astype(float)  # palm down, fingers along +x
    wxyz = quat_from_matrix(R)
    obj0 = np.asarray(inst.object.pose_world)
    rng = np.random.default_rng(seed)
    meta = {"task": "pick", "object": "cube", "seed": seed, "randomize": True, "layout": "juqiao_right",
            "tactile_thresholds": {"groups": {"fingertip": 8.0, "palm": 8.0}, "baseline": [2.0] * 256}}
    if not thresholds:
        del meta["tactile_thresholds"]
    with DemoWriter(path, metadata=meta) as out:
        t0 = 1000.0
        for k in range(int(seconds * rate)):
            t = k / rate
            descend, close, lift = (float(np.clip(x, 0, 1)) for x in (t / 1.5, (t - 1.5) / 1.0, (t - 2.5) / 1.0))
            q = (1 - close) * np.asarray(style.preshape) + close * np.asarray(style.closed)
            hand.set_q(data, hand.coupled(q))
            mujoco.mj_kinematics(model, data)
            wrist = np.concatenate([obj0[:3] + [-0.09, 0.0, 0.09 - 0.06 * descend + 0.1 * lift], wxyz])
            out.write_frame(HandMotionFrame(t_device=math.nan, t_host=t0 + t, wrist=wrist,
                                            keypoints=hand.keypoints_operator(data)))
            taxels = rng.integers(0, 5, 256).astype(np.uint8)
            for region, start in TOUCH.items():
                if t >= start:
                    taxels[layout.slot_index[region]] = 120
            out.write_frame(TaxelFrame(t_device=math.nan, t_host=t0 + t + 0.001, taxels=taxels))
            if k % round(rate / pose_rate) == 0:
                pose = obj0.copy()
                pose[2] += 0.1 * lift
                out.write_frame(ObjectPoseFrame(t_device=math.nan, t_host=t0 + t + 0.002, pose=pose))
    return path


@pytest.fixture(scope="module")
def pick(tmp_path_factory) -> Path:
    return scripted_pick(tmp_path_factory.mktemp("src") / "pick.mcap")


def replay_offline(demo, label: str, hand: str):
    """The recorded per-tick targets, poses and dt through a fresh `Reconstructor`: (contacts, forces)."""
    meta = demo.metadata
    task = get_task(meta["task"])
    spec = get_plugins().hands.get(hand)
    rec = Reconstructor(spec, lambda scene: task.build(scene, object=meta["object"], seed=meta["seed"],
                                                       randomize=meta["randomize"]))
    targets = demo[f"/robot/{label}/targets"].data
    poses = demo["/collect/object_pose"].data
    dts = demo["/collect/tick"].data[:, 2]
    q, q_base = targets[:, : spec.dof], targets[:, spec.dof:]
    rec.reset(q[0], q_base[0], poses[0])
    contacts, forces = [], []
    for i in range(len(targets)):
        state = rec.step(q[i], q_base[i], float(dts[i]), poses[i])
        contacts.append(state.contact)
        forces.append(state.forces)
    return np.array(contacts), np.array(forces)


SYNTHETIC_PICK = "synthetic:pick?seed=0"
"""The synthetic demonstrator's default pick (the default source of ``t2r collect``)."""


@pytest.mark.parametrize("source", ["scripted", "synthetic"])
def test_headless_episode_reads_and_matches_an_offline_reconstruction(pick, tmp_path, source):
    uri = f"replay:{pick}" if source == "scripted" else SYNTHETIC_PICK
    duration = 3.0 if source == "scripted" else 5.0
    opt = CollectOptions(hands=("leap",), sources=(uri,), out=tmp_path, duration=duration, episodes=1)
    collector = Collector(opt)
    summaries = collector.run()
    assert len(summaries) == 1 and summaries[0].kept and summaries[0].stopped_by == "duration"
    # the last state names the arrival of the hand frame its pose follows from: before the tick, and recent
    state = collector.snapshot()
    age = state.t_host - state.hands[0].frame_t_host
    assert 0.0 <= age < 0.5, age
    demo = read_demo(tmp_path / "episode_001.mcap")
    assert demo.complete
    ticks = demo["/collect/tick"].data
    assert 0.5 * 60 * duration <= len(ticks) <= 1.02 * 60 * duration, len(ticks)  # (2 shared cores: not all)
    assert np.array_equal(ticks[:, 0], np.arange(len(ticks)))
    # the raw streams are in the same file
    for topic in ("/human/keypoints", "/human/wrist", "/human/taxels", "/object/pose"):
        assert len(demo[topic]) > 50, topic
    contacts = demo["/robot/leap_right/contacts"].data
    forces = demo["/robot/leap_right/forces"].data
    assert contacts.dtype == bool and contacts.shape == (len(ticks), 8)
    if source == "scripted":  # the scripted pick presses the palm onto the cube; the synthetic grasp may vary
        assert contacts[:, 4:6].any(), "the palm never touched the cube: the fixture lost its contacts"
    offline_c, offline_f = replay_offline(demo, "leap_right", "leap")
    np.testing.assert_array_equal(contacts, offline_c)
    np.testing.assert_allclose(forces, offline_f, rtol=1e-9, atol=1e-9)
    # the summary scores robot against human touch on the recorded ticks
    human = demo["/human/contacts"].data
    assert human.shape == (len(ticks), 9) and human.any()
    s = summaries[0].hands["leap_right"]
    assert 0 <= s["f1_pct"] <= 100 and s["completion"] is not None
    assert demo.metadata["collect_summary"]["hands"]["leap_right"]["f1_pct"] == pytest.approx(s["f1_pct"])


class Stall(Driver):
    """Object poses at 30 Hz for ``live`` seconds, then silence (a tracker that lost the object); ``live=0``
    never sends anything."""

    scheme = "stall"
    kind = "object_pose"

    def __init__(self, target: str = "tracker", live: float = 0.5, pose=(0.0, 0.0, 0.03, 1.0, 0.0, 0.0, 0.0)):
        super().__init__(target)
        self.live, self.pose = live, np.asarray(pose, float)

    def _open_device(self) -> None:
        self._t0 = None

    def _close_device(self) -> None:
        pass

    def _read(self, timeout):
        self._t0 = time.monotonic() if self._t0 is None else self._t0
        if time.monotonic() - self._t0 >= self.live:
            time.sleep(timeout or 0.1)
            return None
        time.sleep(1 / 30)
        return ObjectPoseFrame(t_device=math.nan, t_host=time.time(), pose=self.pose)


def test_a_source_that_stops_is_reported_stale_and_the_loop_goes_on(pick, tmp_path, caplog):
    stall, silent = Stall("lost", live=0.5), Stall("silent", live=0.0)
    opt = CollectOptions(hands=("leap",), sources=(stall, f"replay:{pick}", silent), out=tmp_path, duration=2.0,
                         episodes=1, startup_s=0.8, rate_hz=30.0)
    collector = Collector(opt)
    with caplog.at_level("WARNING", logger="t2r_toolkit.collect"):
        summaries = collector.run()
    status = collector.status()
    lost = next(s for s in status["streams"] if s["name"] == "stall:lost/object")
    assert lost["stale"] and lost["stale_events"] == 1 and not lost["ended"]
    assert next(s for s in status["streams"] if s["name"] == "stall:silent")["stale"]
    from t2r_toolkit.collect.view import status_markdown

    panel = status_markdown(status)  # what the viewer's status panel shows
    assert "`stall:lost/object`" in panel and "**STALE**" in panel and "| compute |" in panel
    stale = summaries[0].stale  # (a loaded machine may also delay the replay's frames past the limit)
    assert stale["stall:lost/object"] == 1 and stale["stall:silent/(no frames)"] == 1
    assert "stall:lost: no object frame for" in caplog.text and "stall:silent: no frame in" in caplog.text
    assert summaries[0].ticks >= 0.5 * 2.0 * 30  # the loop went on
    # while the first tracker was live its pose was used; afterwards the replayed tracker's
    demo = read_demo(summaries[0].path)
    poses, t = demo["/collect/object_pose"].data, demo["/collect/tick"].data[:, 1]
    from_stall = np.all(np.isclose(poses, stall.pose), axis=1)
    assert from_stall[(t > 0.1) & (t < 0.4)].all() and not from_stall[t > 1.0].any()


def test_two_hands_side_by_side_each_replay_exactly(pick, tmp_path):
    opt = CollectOptions(hands=("leap", "allegro_right"), sources=(f"replay:{pick}",), out=tmp_path, duration=2.0,
                         episodes=1)
    summaries = Collector(opt).run()
    demo = read_demo(summaries[0].path)
    assert set(summaries[0].hands) == {"leap_right", "allegro_right"}
    assert demo.metadata["collect"]["hands"]["allegro_right"]["hand"] == "allegro_right"
    for label in ("leap_right", "allegro_right"):
        contacts, forces = replay_offline(demo, label, label)
        np.testing.assert_array_equal(demo[f"/robot/{label}/contacts"].data, contacts)
        np.testing.assert_allclose(demo[f"/robot/{label}/forces"].data, forces, rtol=1e-9, atol=1e-9)
    assert len(demo["/robot/leap_right/targets"]) == len(demo["/robot/allegro_right/targets"]) == len(demo["/collect/tick"])


def test_episode_controls_keep_and_discard(pick, tmp_path):
    opt = CollectOptions(hands=("leap",), sources=(f"replay:{pick}",), out=tmp_path, auto_start=False, rate_hz=30.0)
    collector = Collector(opt)
    script = [(0.3, "start"), (0.9, "stop"), (1.1, "discard"), (1.3, "start"), (2.0, "keep")]

    def operator():
        t0 = time.monotonic()
        for at, command in script:
            time.sleep(max(0.0, t0 + at - time.monotonic()))
            collector.request(command)
        time.sleep(0.3)
        collector.stop("test")

    thread = threading.Thread(target=operator)
    thread.start()
    summaries = collector.run()
    thread.join()
    assert [(s.index, s.kept, s.stopped_by) for s in summaries] == [(1, False, "stop button"), (2, True, "keep button")]
    assert not (tmp_path / "episode_001.mcap").exists()
    assert read_demo(tmp_path / "episode_002.mcap").complete
    assert 0.4 < summaries[1].duration_s < 1.3


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_finalises_the_open_episode(pick, tmp_path, sig):
    """SIGINT headless; SIGTERM with the viewer serving (on a free port, the episode started by --duration)."""
    mode = ["--no-viewer"] if sig == signal.SIGINT else ["--port", "0", "--duration", "30"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "t2r_toolkit.cli", "collect", *mode, "--source",
                             f"replay:{pick}", "--out", str(tmp_path)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    path = tmp_path / "episode_001.mcap"
    deadline = time.monotonic() + 30
    while not path.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    demo = read_demo(path)
    assert demo.complete and demo.metadata["stopped_by"] == sig.name
    assert len(demo["/collect/tick"]) > 20 and len(demo["/human/keypoints"]) > 20
    assert "episode 1: episode_001.mcap kept" in out and f"stopped by {sig.name}" in out
    assert "contact agreement with the human F1" in out
    assert f"1 episode(s) kept in {tmp_path} (stopped: {sig.name})" in err
    assert " Hz  compute p95 " in err  # the progress lines
    if sig == signal.SIGTERM:
        assert "viewer: http://127.0.0.1:" in err



def test_the_object_aware_retargeter_gets_the_tracked_pose_live(pick, tmp_path):
    """``--retargeter kinematic:contact``: built with the task's object, pushed the tick's object pose, its
    fingertips drawn onto the cube while the human holds it; the episode still replays exactly offline."""
    opt = CollectOptions(hands=("leap",), sources=(f"replay:{pick}",), out=tmp_path, duration=3.0, episodes=1,
                         retargeter="kinematic:contact")
    collector = Collector(opt)
    hand = collector.hands[0]
    assert hand.needs.object_pose and hand.retargeter.reference.surface is not None
    flags, push = [], hand.worker._push

    def spy(obs):
        assert obs.object_pose.shape == (7,)
        target = push(obs)
        flags.extend(target.flags)
        return target

    hand.worker._push = spy
    summaries = collector.run()
    assert any(f.startswith("contact:") for f in flags), set(flags)
    demo = read_demo(summaries[0].path)
    contacts, _ = replay_offline(demo, "leap_right", "leap")
    np.testing.assert_array_equal(demo["/robot/leap_right/contacts"].data, contacts)


def test_a_remote_retargeter_gives_the_local_targets_and_raises_its_errors(pick):
    """The retargeter in its own process (several hands' default) answers exactly as in this one; a bad frame's
    error and a failed start reach the caller as they were raised there."""
    from dataclasses import replace

    from t2r_toolkit.errors import T2RError
    from t2r_toolkit.reference.guards import KeypointError
    from t2r_toolkit.retarget.contract import Observation
    from t2r_toolkit.retarget.kinematic import KinematicRetargeter
    from t2r_toolkit.retarget.remote import RemoteRetargeter

    demo = read_demo(pick)
    kp, wrist = demo["/human/keypoints"], demo["/human/wrist"]
    frames = [HandMotionFrame(t_device=float(kp.t[i]), t_host=float(kp.t[i]), keypoints=kp.data[i], wrist=wrist.data[i],
                              side="right") for i in range(0, 60, 6)]
    local = KinematicRetargeter("leap")
    remote = RemoteRetargeter("kinematic", "leap")
    try:
        remote.wait_ready(60.0)
        for f in frames:
            a, b = local.push(Observation(f.t, f)), remote.push(Observation(f.t, f))
            np.testing.assert_array_equal(a.q, b.q)
            np.testing.assert_array_equal(a.q_base, b.q_base)
        with pytest.raises(KeypointError, match="labelled 'left'"):
            remote.push(Observation(frames[0].t, replace(frames[0], side="left")))
    finally:
        remote.close()
    with pytest.raises(T2RError, match="no_such_hand"):
        RemoteRetargeter("kinematic", "no_such_hand").wait_ready(60.0)


def test_the_view_matches_hands_by_label_while_one_has_no_target_yet(pick, tmp_path):
    """A tick publishes only the hands that have a target; the viewer must not draw one hand with another's poses
    (LEAP and Allegro have different bodies: that raised IndexError, or drew silently wrong)."""
    from dataclasses import replace

    from t2r_toolkit.collect.state import HandView, LiveState
    from t2r_toolkit.collect.view import CollectView
    from t2r_toolkit.viewer import serve

    opt = CollectOptions(hands=("leap", "allegro_right"), sources=(f"replay:{pick}",), out=tmp_path, duration=1.0,
                         episodes=1, retarget_processes=False)
    collector = Collector(opt)
    server = serve(port=0)
    try:
        view = CollectView(server, collector, follow_object=False)
        leap, allegro_view = view.views
        leap_before = leap.shown_poses()
        allegro = collector.hands[1]
        data = allegro.rec.data
        data.qpos[:] = np.linspace(0.1, 0.4, allegro.rec.model.nq)  # every joint bent: rotations all along the chains
        mujoco.mj_kinematics(allegro.rec.model, data)
        xpos = data.xpos.copy() + [0.0, 0.0, 0.05]
        hv = HandView(allegro.label, xpos, allegro.rec.data.xquat.copy(), np.zeros(8, bool), None, np.zeros(8))
        view.update(LiveState(1, (hv,), None, None, None, "idle"))  # LEAP has no target yet
        np.testing.assert_array_equal(leap.shown_poses()[0], leap_before[0])  # (NaN: never drawn)
        # the nested frames put every body where its simulation is
        pos, quat = allegro_view.shown_poses()
        b = allegro_view.bodies
        np.testing.assert_allclose(pos, xpos[b] + view.offsets[2], atol=1e-9)
        assert np.all(np.abs(np.sum(quat * allegro.rec.data.xquat[b], axis=1)) > 1 - 1e-12)
        # a move below the tolerances sends nothing; one above it sends only the root's position
        sent = allegro_view.sent
        view.update(LiveState(2, (replace(hv, xpos=xpos + 1e-5),), None, None, None, "idle"))
        assert allegro_view.sent == sent
        view.update(LiveState(3, (replace(hv, xpos=xpos + [0.0, 0.01, 0.0]),), None, None, None, "idle"))
        assert allegro_view.sent == sent + 1
        np.testing.assert_allclose(allegro_view.shown_poses()[0], xpos[b] + [0.0, 0.01, 0.0] + view.offsets[2],
                                   atol=1e-9)
    finally:
        server.stop()
        for h in collector.hands:
            h.close()
        for source in collector.sources:
            source.driver.close()


def test_retarget_worker_never_holds_a_tick_for_a_slow_frame():
    """A fast frame's target lands within the deadline; a slow one (a cold start) does not hold the caller past it,
    lands later, and only the newest of the frames submitted meanwhile is retargeted; errors reach the caller.
    (Bounds are loose: this machine's host sometimes takes a core away for 100+ ms.)"""
    from t2r_toolkit.collect import RetargetWorker

    seen = []

    def push(frame):
        seen.append(frame)
        if frame == "bad":
            raise ValueError("bad frame")
        time.sleep(1.0 if frame == "slow" else 0.001)
        return f"target {frame}"

    worker = RetargetWorker("test", push)
    try:
        worker.submit("fast")
        assert worker.take(time.perf_counter() + 5.0) == (True, "target fast")
        t0 = time.perf_counter()
        worker.submit("slow")
        assert worker.take(t0 + 0.02) is None
        for frame in ("a", "b", "c"):  # the worker is busy: each replaces the last, and the caller does not wait
            worker.submit(frame)
            assert worker.take(time.perf_counter() + 5.0) is None
        assert time.perf_counter() - t0 < 0.5
        results = []
        while time.perf_counter() - t0 < 10 and (True, "target c") not in results:
            results.append(worker.take(time.perf_counter()))
            time.sleep(0.005)
        got = [r for r in results if r]  # the slow target, unless "c" finished before the caller looked again
        assert got in ([(True, "target slow"), (True, "target c")], [(True, "target c")])
        assert seen == ["fast", "slow", "c"]
        worker.submit("bad")
        ok, exc = worker.take(time.perf_counter() + 5.0)
        assert not ok and isinstance(exc, ValueError)
    finally:
        worker.stop()

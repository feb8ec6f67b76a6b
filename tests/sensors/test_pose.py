"""Object poses: the ZMQ stream and the FoundationPose folder, fused with T_world_cam; non-rigid input skipped."""

from __future__ import annotations

import json
import math
import struct
import threading
import time

import numpy as np
import pytest

from t2r_toolkit.sensors.base import SensorError, open_driver
from t2r_toolkit.sensors.pose import (
    NOT_RIGID,
    PoseDirDriver,
    PoseEmulator,
    PoseStreamDriver,
    emulated_T_cam_obj,
    load_transform,
    matrix_to_pose,
    matrix_to_wxyz,
    parse_pose_message,
    pose_to_matrix,
    write_pose_dir,
)

T_WORLD_CAM = pose_to_matrix(np.array([0.1, -0.2, 1.3, math.cos(0.6), math.sin(0.6) * 0.6, 0.0, math.sin(0.6) * 0.8]))


def _expected(T_cam_obj: np.ndarray) -> np.ndarray:
    return matrix_to_pose(T_WORLD_CAM @ T_cam_obj)


def test_quaternion_round_trip_on_random_rotations():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        T = pose_to_matrix(np.r_[rng.normal(size=3), q])
        np.testing.assert_allclose(matrix_to_wxyz(T[:3, :3]), q, atol=1e-12)
        np.testing.assert_allclose(pose_to_matrix(matrix_to_pose(T)), T, atol=1e-12)


def test_a_hand_computed_pose():
    T = np.array([[0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], float)  # 90 deg about z
    np.testing.assert_allclose(matrix_to_pose(T), [1, 2, 3, math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], atol=1e-15)


def test_parse_pose_messages():
    T = emulated_T_cam_obj(4)
    flat = " ".join(repr(float(v)) for v in T.ravel())
    fid, t, M = parse_pose_message(flat.encode())
    assert math.isnan(fid) and math.isnan(t)
    np.testing.assert_array_equal(M, T)
    fid, t, M = parse_pose_message(f"7,{flat.replace(' ', ',')}".encode())
    assert fid == 7 and math.isnan(t)
    fid, t, M = parse_pose_message(f"7 123.5 {flat}".encode())
    assert (fid, t) == (7, 123.5)
    fid, t, M = parse_pose_message(T.astype("<f8").tobytes())
    np.testing.assert_array_equal(M, T)
    fid, t, M = parse_pose_message(struct.pack("<qd16d", 9, 2.5, *T.ravel()))
    assert (fid, t) == (9, 2.5)
    np.testing.assert_array_equal(M, T)
    for bad in (b"1 2 3", b"\x00\xff" * 10, b""):
        with pytest.raises(ValueError):
            parse_pose_message(bad)


def test_pose_stream_skips_non_rigid_nan_and_garbage():
    emu = PoseEmulator(frames=12, rate=200.0, bad={3: "nan", 5: "shear", 7: "garbage"})
    with emu as address, open_driver(f"pose:{address}", T_world_cam=T_WORLD_CAM, object_id="mug") as drv:
        assert isinstance(drv, PoseStreamDriver) and drv.kind == "object_pose"
        frames = []
        deadline = time.monotonic() + 5
        while len(frames) < 9 and time.monotonic() < deadline:
            f = drv.read(timeout=0.5)
            if f is not None:
                frames.append(f)
    assert [k for k, _ in emu.sent] == [0, 1, 2, 4, 6, 8, 9, 10, 11]
    assert len(frames) == 9
    for (k, T), f in zip(emu.sent, frames):
        np.testing.assert_allclose(f.pose, _expected(T), atol=1e-12)
        assert f.object_id == "mug" and f.t_device > 0 and f.t_host >= f.t_device
    assert drv.stats.errors == {NOT_RIGID: 2, "malformed message": 1}
    assert drv.stats.corrupt == 3


@pytest.mark.parametrize("form", ["txt", "npy", "json", "json-key", "array", "pose7"])
def test_T_world_cam_forms(tmp_path, form):
    if form == "txt":
        np.savetxt(tmp_path / "T.txt", T_WORLD_CAM)
        value = str(tmp_path / "T.txt")
    elif form == "npy":
        np.save(tmp_path / "T.npy", T_WORLD_CAM)
        value = tmp_path / "T.npy"
    elif form == "json":
        (tmp_path / "T.json").write_text(json.dumps(T_WORLD_CAM.tolist()))
        value = str(tmp_path / "T.json")
    elif form == "json-key":
        (tmp_path / "cal.json").write_text(json.dumps({"T_world_cam": T_WORLD_CAM.tolist(), "other": 1}))
        value = str(tmp_path / "cal.json")
    elif form == "array":
        value = T_WORLD_CAM.tolist()
    else:
        value = matrix_to_pose(T_WORLD_CAM)
    np.testing.assert_allclose(load_transform(value), T_WORLD_CAM, atol=1e-12)


def test_T_world_cam_must_be_rigid(tmp_path):
    bad = T_WORLD_CAM.copy()
    bad[:3, :3] *= 1.1
    with pytest.raises(SensorError, match="not a rigid transform.*orthonormal"):
        PoseStreamDriver("tcp://127.0.0.1:1", T_world_cam=bad)
    with pytest.raises(SensorError, match="no such file"):
        load_transform(str(tmp_path / "nope.txt"))


def test_pose_dir_with_a_non_rigid_matrix_and_a_nan(tmp_path):
    poses = [emulated_T_cam_obj(k) for k in range(10)]
    poses[2] = poses[2].copy()
    poses[2][:3, :3] = poses[2][:3, :3] @ np.diag([1, 1, -1.0])  # a reflection
    poses[6] = poses[6].copy()
    poses[6][0, 3] = np.nan
    write_pose_dir(tmp_path, poses, start_id=100)
    np.savetxt(tmp_path / "T_world_cam.txt", T_WORLD_CAM)
    drv = open_driver(f"pose-dir:{tmp_path}", T_world_cam=str(tmp_path / "T_world_cam.txt"), rate=15.0)
    assert isinstance(drv, PoseDirDriver)
    with drv:
        frames = list(drv)
    good = [k for k in range(10) if k not in (2, 6)]
    assert len(frames) == 8
    for k, f in zip(good, frames):
        np.testing.assert_allclose(f.pose, _expected(poses[k]), atol=1e-12)
        assert f.t_device == pytest.approx((100 + k) / 15.0)
    assert drv.stats.errors == {NOT_RIGID: 2}


def test_pose_dir_follow_waits_for_new_files(tmp_path):
    folder = write_pose_dir(tmp_path, [emulated_T_cam_obj(0)])
    with PoseDirDriver(str(folder), follow=True, poll_interval=0.01) as drv:
        assert drv.read(timeout=0.5) is not None
        assert drv.read(timeout=0.1) is None  # nothing new yet

        def later():
            time.sleep(0.1)
            write_pose_dir(tmp_path, [emulated_T_cam_obj(1)], start_id=1)

        threading.Thread(target=later).start()
        f = drv.read(timeout=2.0)
    assert f is not None and f.t_device == pytest.approx(1 / 30)
    np.testing.assert_allclose(f.pose, matrix_to_pose(emulated_T_cam_obj(1)), atol=1e-12)


def test_pose_dir_realtime_paces_at_the_rate(tmp_path):
    folder = write_pose_dir(tmp_path, frames=6)
    with PoseDirDriver(str(folder), rate=50.0, realtime=True) as drv:
        t = time.monotonic()
        frames = list(drv)
        elapsed = time.monotonic() - t
    assert len(frames) == 6 and 0.08 <= elapsed < 0.5


def test_missing_pose_dir_is_an_error(tmp_path):
    with pytest.raises(SensorError, match="no such folder"):
        PoseDirDriver(str(tmp_path / "nowhere")).open()


def test_pose_dir_emulator_feeds_a_following_driver():
    from t2r_toolkit.sensors.pose import PoseDirEmulator

    with PoseDirEmulator(rate=100.0, frames=8) as folder, PoseDirDriver(folder, follow=True, rate=100.0) as drv:
        frames = []
        deadline = time.monotonic() + 5
        while len(frames) < 8 and time.monotonic() < deadline:
            f = drv.read(timeout=0.2)
            if f is not None:
                frames.append(f)
    assert len(frames) == 8 and drv.stats.corrupt == 0
    for k, f in enumerate(frames):
        np.testing.assert_allclose(f.pose, matrix_to_pose(emulated_T_cam_obj(k, 100.0)), atol=1e-12)
        assert f.t_device == pytest.approx(k / 100.0)


def test_pose_stream_drops_repeated_frame_ids():
    import zmq

    ctx = zmq.Context.instance()
    push = ctx.socket(zmq.PUSH)
    port = push.bind_to_random_port("tcp://127.0.0.1")
    T = " ".join(repr(float(v)) for v in np.eye(4).ravel())
    try:
        with PoseStreamDriver(f"tcp://127.0.0.1:{port}") as drv:
            for fid in (1, 2, 2, 1, 3):
                push.send(f"{fid} {T}".encode())
            got = [drv.read(timeout=1.0) for _ in range(3)]
            assert drv.read(timeout=0.2) is None
    finally:
        push.close(linger=0)
    assert all(f is not None for f in got)
    assert drv.stats.duplicates == 1 and drv.stats.out_of_order == 1

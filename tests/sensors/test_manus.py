"""MANUS through its emulator on 127.0.0.1: decoding, conventions, the operator frame, malformed lines."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from t2r_toolkit.sensors.base import SensorError, open_driver
from t2r_toolkit.sensors.manus import (
    NODE_TO_KEYPOINT,
    ManusDriver,
    ManusEmulator,
    emulated_hand,
    operator_frame,
    parse_line,
    sdk_line_fields,
    sdk_to_world_matrix,
    skeleton_to_hand,
)
from t2r_toolkit.sensors.pose import wxyz_to_matrix


def _read(driver, n: int, timeout: float = 5.0) -> list:
    frames, deadline = [], time.monotonic() + timeout
    while len(frames) < n and time.monotonic() < deadline:
        f = driver.read(timeout=0.5)
        if f is not None:
            frames.append(f)
    return frames


def _truth(k: int, side: str = "right", rate: float = 300.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the emulator at ``rate`` sent as its k-th sample."""
    wrist, nodes, flex = emulated_hand(k, rate, side)
    return wrist, nodes[list(NODE_TO_KEYPOINT)], np.degrees(flex).ravel()


def test_node_mapping_takes_mcp_pip_dip_tip_of_each_finger():
    assert len(NODE_TO_KEYPOINT) == 21 and NODE_TO_KEYPOINT[0] == 0
    assert NODE_TO_KEYPOINT[1:5] == (1, 2, 3, 4)  # thumb: its 4 nodes
    for finger, base in enumerate((5, 10, 15, 20)):  # metacarpal node skipped, proximal = MCP ... tip
        assert NODE_TO_KEYPOINT[5 + 4 * finger: 9 + 4 * finger] == tuple(range(base + 1, base + 5))


def test_yup_left_handed_to_zup_right_handed():
    M = sdk_to_world_matrix("manus-yup-lh")
    assert np.linalg.det(M) == -1  # a change of handedness
    np.testing.assert_array_equal(M @ [1.0, 2.0, 3.0], [3.0, -1.0, 2.0])  # z forward -> x, x right -> -y, y up -> z


def test_parse_line_formats():
    kind, ergo = parse_line(",".join(["1.5"] * 40))
    assert kind == "ergonomics" and ergo.shape == (40,)
    wrist, nodes, _ = emulated_hand(3)
    one = sdk_line_fields(wrist, nodes, "manus-yup-lh", "0xabc")
    kind, skeletons = parse_line(",".join(one))
    assert kind == "skeletons" and len(skeletons) == 1 and skeletons[0][0] == "0xabc" and skeletons[0][1].shape == (25, 7)
    kind, skeletons = parse_line(",".join(one + one))
    assert len(skeletons) == 2
    for bad in ("1,2,3", ",".join(["x"] + one[1:]), ",".join(one[:-1] + ["nan"]), ",".join(one[:5] + ["oops"] + one[6:])):
        with pytest.raises(ValueError):
            parse_line(bad)


def test_operator_frame_properties():
    """Origin at the wrist, z towards the middle MCP, x out of the palm, y towards the thumb (right hand)."""
    wrist, nodes, _ = emulated_hand(17)
    line = sdk_line_fields(wrist, nodes, "manus-yup-lh", "0x1")
    _, [(_, sdk_nodes)] = parse_line(",".join(line))
    pose, kp = skeleton_to_hand(sdk_nodes, "manus-yup-lh", "right")
    assert (kp[0] == 0).all()
    np.testing.assert_allclose(kp[9, :2], 0.0, atol=1e-12)
    assert kp[9, 2] > 0.05
    assert abs(kp[5, 0] - kp[17, 0]) < 1e-12 and kp[5, 1] > kp[17, 1]  # index MCP on the thumb side
    assert kp[4, 1] > 0 and kp[8, 0] > kp[5, 0]  # thumb tip towards +y; a flexed finger bends out of the palm
    R = wxyz_to_matrix(pose[3:])
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_emulator_to_driver_yup_lh(tmp_path):
    emu = ManusEmulator(frames=22, bad_every=5, rate=300.0)
    with emu as address:
        with open_driver(f"manus:{address}") as drv:
            assert isinstance(drv, ManusDriver) and drv.kind == "hand_motion"
            frames = _read(drv, 22)
        emu.wait()
    assert len(frames) == 22 and emu.sent == list(range(22))
    for k, f in zip(emu.sent, frames):
        wrist, kp, ergo = _truth(k)
        np.testing.assert_allclose(f.keypoints, kp, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.wrist, wrist, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(f.ergonomics, ergo)  # plain floats: exact
        assert f.side == "right" and math.isnan(f.t_device) and f.t_host > 0
    # lines after skeletons 5, 10, 15, 20: a wrong field count, a non-number, a NaN, a wrong count
    assert drv.stats.corrupt == 4 and drv.stats.errors == {"malformed CSV line": 4}
    assert drv.stats.frames == 22


def test_operator_convention_is_bit_for_bit():
    emu = ManusEmulator(frames=10, frame="operator", ergonomics=False, rate=300.0)
    with emu as address, ManusDriver(address, frame="operator") as drv:
        frames = _read(drv, 10)
    assert len(frames) == 10
    for k, f in zip(emu.sent, frames):
        wrist, kp, _ = _truth(k)
        np.testing.assert_array_equal(f.keypoints, kp)
        np.testing.assert_array_equal(f.wrist, wrist)
        assert f.ergonomics is None


def test_both_hands_select_the_left():
    emu = ManusEmulator(frames=8, hands="both", rate=300.0)
    with emu as address, ManusDriver(address, side="left") as drv:
        frames = _read(drv, 8)
    assert len(frames) == 8
    for k, f in zip(emu.sent, frames):
        wrist, kp, ergo = _truth(k, "left")
        np.testing.assert_allclose(f.keypoints, kp, atol=1e-12)
        np.testing.assert_allclose(f.wrist, wrist, atol=1e-12)
        np.testing.assert_array_equal(f.ergonomics, ergo)
        assert f.side == "left" and f.keypoints[5, 1] < f.keypoints[17, 1]  # y towards the little finger


def test_glove_id_picks_the_skeleton():
    emu = ManusEmulator(frames=4, hands="both", rate=300.0)
    with emu as address:
        # the emulator's left glove; ``side`` still says which hand it is (the operator frame's y)
        with ManusDriver(address, glove_id="0x5e6f7a8b", side="left") as drv:
            frames = _read(drv, 4)
    wrist, _, _ = _truth(emu.sent[0], "left")
    np.testing.assert_allclose(frames[0].wrist, wrist, atol=1e-12)


def test_conflate_keeps_only_the_newest_line():
    emu = ManusEmulator(frames=30, rate=2000.0, ergonomics=False)
    with emu as address, ManusDriver(address, conflate=True) as drv:
        deadline = time.monotonic() + 5
        while not emu.sent or emu.sent[-1] < 29:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(0.2)
        frames = _read(drv, 30, timeout=0.6)
    assert len(frames) == 1
    np.testing.assert_allclose(frames[0].wrist, _truth(29, rate=2000.0)[0], atol=1e-12)


def test_bad_options_are_errors():
    with pytest.raises(SensorError, match="side='middle'"):
        ManusDriver("tcp://127.0.0.1:1", side="middle")
    with pytest.raises(SensorError, match="frame='yup'.*manus-yup-lh"):
        ManusDriver("tcp://127.0.0.1:1", frame="yup")
    with pytest.raises(SensorError, match="not a ZMQ endpoint"):
        ManusDriver("/dev/ttyUSB0").open()


def test_degenerate_skeleton_is_rejected():
    kp = np.zeros((21, 3))
    with pytest.raises(ValueError, match="degenerate"):
        operator_frame(kp, "right")

"""`t2r eval` end to end on a synthetic demonstration, and tactile fidelity against recorded robot touch."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import t2r

from t2r_toolkit.demo.format import DemoWriter
from t2r_toolkit.demo.prepare import zero_order_hold
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.eval.evaluate import evaluate_demo, summary_rows
from t2r_toolkit.eval.metrics import evaluate_contacts
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.sensors.robot_tactile import align_to_hand
from t2r_toolkit.sensors.touch import human_touch
from t2r_toolkit.types import ChannelsFrame


@pytest.fixture(scope="module")
def pick_demo(tmp_path_factory):
    from t2r_toolkit.synth import synthesize

    path = tmp_path_factory.mktemp("demos") / "pick.mcap"
    synthesize("pick", object="cube", style="pinch", seed=1, path=path)
    return path


def test_preference_alignment_matches_the_parts(pick_demo):
    spec = get_plugins().hands.get("leap")
    ev = evaluate_demo(pick_demo, spec)
    K = len(spec.tactile_regions)
    assert ev.robot.shape == ev.human.shape == (ev.frames, K) and ev.frames > 100
    # the human side is the demo's own touch, binarised at the glove rate and held onto the eval clock
    touch = human_touch(read_demo(pick_demo))
    t_abs = ev.t + ev.t_start
    np.testing.assert_array_equal(ev.human, align_to_hand(zero_order_hold(touch.t, touch.contact, t_abs), spec))
    assert ev.human.any(), "a pinch demo must carry human touch"
    # the counts are exactly those of the two timelines
    again = evaluate_contacts(ev.robot, ev.human, ev.t)
    assert again.counts == ev.preference.counts
    assert ev.fidelity is None and ev.completion is None  # tracked mode, no robot streams
    row = summary_rows([ev])[0]
    assert 0 <= row["preference"]["f1_pct"] <= 100 and row["frames"] == ev.frames


def test_free_mode_scores_completion_and_object_error(pick_demo):
    ev = evaluate_demo(pick_demo, get_plugins().hands.get("leap"), mode="free")
    assert ev.completion is not None and 0.0 <= ev.completion <= 1.0
    assert ev.object_error is not None and ev.object_error["reference_motion_mm"] > 50  # the cube was carried


def test_the_object_aware_reference_presses_where_the_plain_one_opens_the_pinch(pick_demo):
    """Scaled 1.25x about the wrist, the human's pinch of the cube is too wide for LEAP's tips to press; with the
    fingertips the human holds on the cube put on it (`kinematic:contact`), the free replay lifts it."""
    import mujoco

    from t2r_toolkit.demo.metadata import DemoMetadata
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

    obj = task_object_geometry(scene_builder(DemoMetadata.of(read_demo(pick_demo)))).mjspec().compile()
    assert obj.ngeom == 1 and obj.geom_type[0] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(obj.geom_size[0], 0.03, atol=0.01)  # the 6 cm cube, within the task's jitter
    spec = get_plugins().hands.get("leap")
    plain = evaluate_demo(pick_demo, spec, mode="free", retargeter="kinematic")
    aware = evaluate_demo(pick_demo, spec, mode="free", retargeter="kinematic:contact")
    assert aware.completion == 1.0 and plain.completion < 0.5
    assert aware.preference.row()["recall_pct"] > plain.preference.row()["recall_pct"] + 20


def test_tactile_fidelity_against_recorded_robot_touch(tmp_path, pick_demo):
    """A copy of the demo with TwinTac/FSR streams whose contacts equal the reconstruction: fidelity F1 = 100 %."""
    spec = get_plugins().hands.get("leap")
    ev = evaluate_demo(pick_demo, spec)
    demo = read_demo(pick_demo)
    path = tmp_path / "with_robot.mcap"
    rng = np.random.default_rng(0)
    t_abs = ev.t + ev.t_start
    with DemoWriter(path, metadata=demo.metadata) as out:
        for topic, stream in demo.streams.items():
            for k in range(len(stream)):
                out.write(topic, stream.data[k], float(stream.t_device[k]), float(stream.t_host[k]))
        # 1.5 s unloaded before the first tick (calibration), then the reconstructed contacts as readings
        pre = np.arange(-1.5, 0, 1 / 30) + t_abs[0]
        for tk in pre:
            out.write_frame(ChannelsFrame(np.nan, float(tk), 100 + rng.normal(0, 1, 8)), source="twintac:/dev/ttyUSB0")
            out.write_frame(ChannelsFrame(np.nan, float(tk), np.zeros(4)), source="fsr:/dev/ttyUSB1")
        for k, tk in enumerate(t_abs):
            c = ev.robot[k]
            tw = 100 + rng.normal(0, 1, 8)
            tw[:4] += 200 * c[:4]
            out.write_frame(ChannelsFrame(np.nan, float(tk), tw), source="twintac:/dev/ttyUSB0")
            out.write_frame(ChannelsFrame(np.nan, float(tk), 300.0 * c[4:]), source="fsr:/dev/ttyUSB1")
        for tk in t_abs[-1] + np.arange(1, 30) / 30:  # past the end, so the streams' common span is unchanged
            out.write_frame(ChannelsFrame(np.nan, float(tk), 100 + rng.normal(0, 1, 8)), source="twintac:/dev/ttyUSB0")
            out.write_frame(ChannelsFrame(np.nan, float(tk), np.zeros(4)), source="fsr:/dev/ttyUSB1")
    again = evaluate_demo(path, spec)
    assert again.fidelity is not None
    np.testing.assert_array_equal(again.real, ev.robot)
    assert again.fidelity.counts.fp == again.fidelity.counts.fn == 0


def test_cli_prints_the_tables_and_writes_json_and_plots(tmp_path, pick_demo):
    out = tmp_path / "eval"
    result = t2r("eval", str(pick_demo), "--hand", "leap", "--out", str(out), "--plot")
    assert result.code == 0, result.err
    lines = result.out.splitlines()
    assert lines[0] == "Preference alignment on leap_right (kinematic:contact, tracked): reconstructed vs human touch"
    assert lines[1].split() == ["DEMO", "FRAMES", "F1", "%", "ONSET", "ms", "FPR", "%", "PREC", "%", "REC", "%",
                                "COMPL", "%", "OBJ", "ERR", "%"]
    assert lines[2].startswith("pick ")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["hand"] == "leap_right" and metrics["rows"][0]["demo"] == "pick"
    assert (out / "pick_contacts.png").stat().st_size > 1000


def test_cli_bad_input_exits_2(tmp_path, pick_demo):
    missing = t2r("eval", str(tmp_path / "none.mcap"), "--hand", "leap")
    assert missing.code == 2 and "no such demonstration file" in missing.err
    mode = t2r("eval", str(pick_demo), "--mode", "kinematic")
    assert mode.code == 2 and mode.err.strip() == "error: --mode 'kinematic': expected tracked or free"
    hand = t2r("eval", str(pick_demo), "--hand", "leapp")
    assert hand.code == 2 and "no hand named 'leapp'" in hand.err

"""``t2r sensors record`` end to end with emulated sources, and ``t2r demo info``."""

from __future__ import annotations

import json
import logging
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from t2r_toolkit.cli.demo import app as demo_app
from t2r_toolkit.cli.record import record, split_options
from t2r_toolkit.demo.format import DemoWriter
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.errors import T2RError
from t2r_toolkit.sensors.manus import ManusEmulator
from t2r_toolkit.sensors.pose import PoseEmulator
from t2r_toolkit.types import TaxelFrame

REPO = Path(__file__).resolve().parents[1]


def test_split_options():
    assert split_options("pose-dir:/d/ob_in_cam?rate=15&follow=true&object_id=mug") == (
        "pose-dir:/d/ob_in_cam", {"rate": 15, "follow": True, "object_id": "mug"})
    assert split_options("manus:tcp://127.0.0.1:8000") == ("manus:tcp://127.0.0.1:8000", {})


def test_record_two_emulated_sources(tmp_path, capsys):
    out = tmp_path / "rec.mcap"
    layout = tmp_path / "my_layout.toml"
    layout.write_text("# a layout file\n")
    with ManusEmulator() as manus, PoseEmulator() as pose:
        record([f"manus:{manus}", f"pose:{pose}?object_id=mug"], out, duration=1.0, task="pick", object_name="mug",
               layout=str(layout), meta=["T_world_cam=[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]", "note=first try"])
    err = capsys.readouterr().err
    demo = read_demo(out)
    assert demo.complete
    assert set(demo.topics) == {"/human/wrist", "/human/keypoints", "/human/ergonomics", "/object/pose"}
    assert 60 <= len(demo["/human/wrist"]) <= 100  # ~90 Hz for ~1 s
    assert 18 <= len(demo["/object/pose"]) <= 35  # ~30 Hz
    assert len(demo["/human/keypoints"]) == len(demo["/human/wrist"])
    assert demo["/object/pose"].meta["object_id"] == "mug"
    assert demo["/human/wrist"].meta["source"] == f"manus:{manus}"
    md = demo.metadata
    assert md["task"] == "pick" and md["object"] == "mug" and md["note"] == "first try"
    assert md["T_world_cam"] == np.eye(4).tolist()
    assert md["layout"] == "my_layout.toml" and demo.attachments["my_layout.toml"] == b"# a layout file\n"
    assert md["stopped_by"] == "duration"
    stats = md["driver_stats"]
    assert set(stats) == {f"manus:{manus}", f"pose:{pose}"}
    assert stats[f"manus:{manus}"]["frames"] == len(demo["/human/wrist"])
    assert f"/human/wrist {len(demo['/human/wrist'])}" in err  # progress: frames per stream
    assert "messages in 4 streams (duration)" in err


def test_a_device_that_disappears_ends_only_its_thread(tmp_path, caplog):
    out = tmp_path / "gone.mcap"
    manus = ManusEmulator(frames=20)  # ~0.22 s of data, then silence
    with manus as m_addr, PoseEmulator() as p_addr, caplog.at_level(logging.WARNING):
        record([f"manus:{m_addr}?idle_timeout=0.3", f"pose:{p_addr}"], out, duration=1.2, quiet=True)
    demo = read_demo(out)
    assert len(demo["/human/wrist"]) == 20
    pose_t = demo["/object/pose"].t_host
    assert pose_t[-1] - demo["/human/wrist"].t_host[-1] > 0.5  # the pose went on after the glove was gone
    gone = demo.metadata["driver_stats"][f"manus:{m_addr}"]["errors"]
    assert any(k.startswith("device gone") for k in gone)
    assert any("device gone" in r.getMessage() and "goes on" in r.getMessage() for r in caplog.records)


def test_recording_ends_when_every_source_has_ended(tmp_path):
    from t2r_toolkit.sensors.pose import write_pose_dir

    folder = write_pose_dir(tmp_path, frames=12)
    out = tmp_path / "dir.mcap"
    t = time.monotonic()
    record([f"pose-dir:{folder}?rate=30"], out, duration=None, quiet=True)
    assert time.monotonic() - t < 2.0
    demo = read_demo(out)
    assert len(demo["/object/pose"]) == 12 and demo.metadata["stopped_by"] == "sources ended"


def test_an_unknown_source_fails_before_any_file_is_written(tmp_path):
    out = tmp_path / "never.mcap"
    with pytest.raises(T2RError, match="nosuch"):
        record(["nosuch:thing"], out, duration=0.1)
    assert not out.exists()


SUBPROCESS = "import typer; from t2r_toolkit.cli.record import record; typer.run(record)"


def test_sigterm_to_a_recording_subprocess_closes_the_file(tmp_path):
    out = tmp_path / "term.mcap"
    with ManusEmulator() as manus, PoseEmulator() as pose:
        proc = subprocess.Popen([sys.executable, "-c", SUBPROCESS, f"manus:{manus}", f"pose:{pose}", "--out", str(out),
                                 "--task", "wipe"], stderr=subprocess.PIPE, text=True, cwd=REPO)
        try:
            line = proc.stderr.readline()  # the first progress line, after ~1 s of recording
            assert "/human/wrist" in line, line
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0, err
    assert "(SIGTERM)" in err
    demo = read_demo(out)
    assert demo.complete and demo.metadata["stopped_by"] == "SIGTERM" and demo.metadata["task"] == "wipe"
    assert len(demo["/human/wrist"]) >= 60 and len(demo["/object/pose"]) >= 20


# -- t2r demo info --------------------------------------------------------------------------------
def _taxel_demo(path: Path, metadata: dict) -> None:
    """200 frames at 100 Hz; the thumb tip (T1) pressed during the second half."""
    from t2r_toolkit.plugins import get_plugins

    t1 = get_plugins()["tactile_layouts"].get("juqiao_right").slot_index["T1"]
    with DemoWriter(path, metadata=metadata) as w:
        for i in range(200):
            taxels = np.zeros(256, np.uint8)
            if i >= 100:
                taxels[t1] = 80
            w.write_frame(TaxelFrame(t_device=math.nan, t_host=100.0 + i * 0.01 + (0.5 if i >= 150 else 0.0),
                                     taxels=taxels))


def test_info_text_and_json(tmp_path):
    path = tmp_path / "d.mcap"
    _taxel_demo(path, {"task": "pick", "layout": "juqiao_right", "tactile_thresholds": {"fingertip": 10, "palm": 10}})
    runner = CliRunner()
    result = runner.invoke(demo_app, ["info", str(path)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == f"{path}: complete"
    assert lines[1] == "duration 2.49 s, 1 streams, 200 messages"
    assert lines[2].split() == ["STREAM", "MESSAGES", "RATE_HZ", "DTYPE", "SHAPE", "GAPS", "LONGEST_GAP_S"]
    assert lines[3].split() == ["/human/taxels", "200", "100.00", "|u1", "256", "1", "0.510"]
    assert "metadata: layout, t2r.format, tactile_thresholds, task" in lines
    assert "contacts (layout juqiao_right, thresholds: metadata):" in lines
    rows = [line.split() for line in lines[lines.index("contacts (layout juqiao_right, thresholds: metadata):") + 2:]]
    assert rows == [["T1", "50.0%"]] + [[r, "0.0%"] for r in ("T2", "T3", "T4", "T5", "P1", "P2", "P3", "P4")]
    result = runner.invoke(demo_app, ["info", str(path), "--json"])
    d = json.loads(result.output)
    assert d["streams"]["/human/taxels"]["messages"] == 200 and d["streams"]["/human/taxels"]["gaps"] == 1
    assert d["contact_fractions"]["T1"] == 0.5 and d["contact_fractions"]["P4"] == 0.0


def test_info_reports_an_unknown_layout_and_still_shows_the_rest(tmp_path):
    path = tmp_path / "d.mcap"
    _taxel_demo(path, {"layout": "juqiao_middle"})
    result = CliRunner().invoke(demo_app, ["info", str(path)])
    assert result.exit_code == 0
    assert "contacts: layout 'juqiao_middle': cannot compute contact fractions" in result.output
    assert "/human/taxels" in result.output


def test_info_without_a_layout_and_on_a_bad_file(tmp_path):
    path = tmp_path / "d.mcap"
    _taxel_demo(path, {})
    result = CliRunner().invoke(demo_app, ["info", str(path)])
    assert "contacts: no tactile layout named in the metadata" in result.output
    bad = tmp_path / "bad.mcap"
    bad.write_text("nope")
    result = CliRunner().invoke(demo_app, ["info", str(bad)])
    assert result.exit_code != 0 and isinstance(result.exception, T2RError)


def test_info_reports_a_damaged_chunk_and_a_crafted_channel_in_one_line(tmp_path):
    """The real CLI: a flipped byte is reported (and the rest read); bad channel metadata is one error line."""
    from conftest import run_t2r
    from mcap.reader import make_reader
    from test_demo import _with_channel_metadata

    path = tmp_path / "d.mcap"
    _taxel_demo(path, {})
    with open(path, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 5] ^= 0xFF
    path.write_bytes(bytes(data))
    crafted = _with_channel_metadata(tmp_path, "crafted.mcap", {"dtype": "O", "shape": "[4]"})
    runner = CliRunner()
    damaged, json_out = runner.invoke(demo_app, ["info", str(path)]), runner.invoke(demo_app, ["info", str(path), "--json"])
    bad = run_t2r("demo", "info", str(crafted))  # the real command line: its error handler prints the one line
    read = read_demo(path)
    lost = 200 - len(read["/human/taxels"])
    assert damaged.exit_code == 0 and lost > 0
    first = damaged.stdout.splitlines()[0]
    assert first == (f"{path}: complete; DAMAGED: 1 stretch(es) skipped (bytes {read.damaged[0][0]}-"
                     f"{read.damaged[0][1]}), {lost} messages lost, the rest read")
    assert json.loads(json_out.stdout)["messages_lost"] == lost
    assert bad.code == 2 and "Traceback" not in bad.err
    assert bad.err == f"error: {crafted}: channel '/robot/targets': dtype 'O' cannot be read from raw bytes; " \
                      "expected numbers, bools or strings\n"

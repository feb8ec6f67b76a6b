"""Exact output of `t2r hands list` and the JSON shape other tools rely on (the CLI run in-process)."""

from __future__ import annotations

import json

from conftest import t2r

LEAP_ROW = ("leap_right  right   16  8  thumb_tip index_tip middle_tip ring_tip palm_1 palm_2 palm_3 palm_4  "
            "builtin.hands")


def test_hands_list_exact_output():
    result = t2r("hands", "list", only_builtins=True)
    assert result.code == 0, result.err
    assert result.out == (
        "NAME        SIDE   DOF  K  TACTILE REGIONS                                                      PLUGIN\n"
        + LEAP_ROW + "\n"
    )


def test_hands_list_json():
    result = t2r("hands", "list", "--json", only_builtins=True)
    assert result.code == 0, result.err
    (leap,) = json.loads(result.out)
    assert {k: leap[k] for k in ("name", "side", "dof", "plugin")} == {
        "name": "leap_right", "side": "right", "dof": 16, "plugin": "builtin.hands"}
    assert leap["regions"] == ["thumb_tip", "index_tip", "middle_tip", "ring_tip",
                               "palm_1", "palm_2", "palm_3", "palm_4"]
    assert leap["aliases"] == ["leap"]


def test_hands_show_lists_joints_keypoints_and_regions():
    result = t2r("hands", "show", "leap", only_builtins=True)
    assert result.code == 0, result.err
    lines = result.out.splitlines()
    assert lines[0].startswith("leap_right (right hand, 16 DoF) from ")
    assert " 1  1      -0.314  +2.230  -18.0..+127.8\n" in result.out  # joint "1": MCP flexion
    assert any(line.split() == ["index_tip", "T2", "twintac:1", "index_tip_pad"] for line in lines)
    assert any(line.split() == ["4", "thumb_tip_head", "site", "1.0"] for line in lines)


def test_unknown_hand_is_one_line_exit_2():
    result = t2r("hands", "show", "leapp", only_builtins=True)
    assert result.code == 2
    assert result.err == "error: no hand named 'leapp'; registered: leap, leap_right; did you mean 'leap'?\n"


def test_hands_show_view_screenshot_renders_the_regions(tmp_path):
    """`--view --screenshot` renders the viser page in headless Chromium: the tactile regions' colours show."""
    from pathlib import Path

    import numpy as np
    import pytest
    from PIL import Image

    if not Path("/usr/bin/chromium").exists():
        pytest.skip("no browser: needs Debian's chromium at /usr/bin/chromium (apt-get install chromium)")
    shot = tmp_path / "leap.png"
    result = t2r("hands", "show", "leap", "--view", "--screenshot", str(shot), only_builtins=True)
    assert result.code == 0, result.err
    assert f"wrote {shot}" in result.out
    pixels = np.asarray(Image.open(shot).convert("RGB")).reshape(-1, 3).astype(int)
    for colour in ((230, 80, 60), (60, 160, 230)):  # the first two regions (thumb_tip, index_tip), lit or shaded
        direction = np.asarray(colour) / np.linalg.norm(colour)
        norms = np.linalg.norm(pixels, axis=1)
        close = (pixels @ direction) / np.maximum(norms, 1) > 0.995
        assert (close & (norms > 60)).sum() > 50, colour

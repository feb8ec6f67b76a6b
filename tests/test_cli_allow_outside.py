"""``--allow-outside`` on ``t2r retarget``, ``t2r eval``, ``t2r collect`` and ``t2r export``, as on ``t2r hands
check``: a hand file given by path whose model lies outside its own folder is refused (one line naming the file,
the field and the flag, exit code 2) unless the flag is given; with it the command runs on that hand.

The hand file is a copy of LEAP's in ``plugin/`` whose ``model`` is ``../leap_right.xml``, the MJCF beside the folder.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import LEAP_TOML, t2r
from test_collect import scripted_pick

from t2r_toolkit.demo.reader import read_demo


@pytest.fixture(scope="module")
def hand(tmp_path_factory):
    root = tmp_path_factory.mktemp("outside")
    (root / "plugin").mkdir()
    shutil.copyfile(LEAP_TOML.parent / "leap_right.xml", root / "leap_right.xml")
    text = LEAP_TOML.read_text().replace('model = "leap_right.xml"', 'model = "../leap_right.xml"', 1)
    (root / "plugin" / "leap_right.toml").write_text(text)
    return root / "plugin" / "leap_right.toml"


@pytest.fixture(scope="module")
def pick(tmp_path_factory):
    """1 s of a scripted pick (replayed in real time by collect)."""
    return scripted_pick(tmp_path_factory.mktemp("src") / "pick.mcap", seconds=1.0)


def refused(result) -> None:
    assert result.code == 2, result.err
    line = result.err.strip()
    assert "\n" not in line and line.startswith("error: leap_right.toml: model: "), result.err
    assert "lies outside the hand's folder" in line and "pass --allow-outside to read it" in line, line


def test_retarget_takes_allow_outside(hand, pick, tmp_path):
    out = tmp_path / "q.npz"
    refused(t2r("retarget", str(pick), "--hand", str(hand), "--out", str(out), only_builtins=True))
    assert not out.exists()
    result = t2r("retarget", str(pick), "--hand", str(hand), "--out", str(out), "--allow-outside", only_builtins=True)
    assert result.code == 0, result.err
    assert np.load(out)["q"].shape[1] == 16


def test_eval_takes_a_hand_file_and_allow_outside(hand, pick, tmp_path):
    args = ("eval", str(pick), "--hand", str(hand), "--retargeter", "kinematic", "--json")
    refused(t2r(*args, only_builtins=True))
    result = t2r(*args, "--allow-outside", only_builtins=True)
    assert result.code == 0, result.err
    assert '"f1_pct"' in result.out


def test_collect_takes_a_hand_file_and_allow_outside(hand, pick, tmp_path):
    args = ("collect", "--no-viewer", "--quiet", "--source", f"replay:{pick}", "--hand", str(hand),
            "--retargeter", "kinematic", "--out", str(tmp_path))
    refused(t2r(*args, only_builtins=True))
    assert not list(tmp_path.glob("*.mcap"))  # refused before any source opened
    result = t2r(*args, "--allow-outside", only_builtins=True)
    assert result.code == 0, result.err
    assert result.out.startswith("episode 1: episode_001.mcap kept, ")
    assert "/robot/leap_right/targets" in read_demo(tmp_path / "episode_001.mcap")


def test_export_takes_a_hand_file_and_allow_outside(hand, tmp_path):
    from t2r_toolkit.synth import synthesize

    demo = tmp_path / "pick.mcap"
    synthesize("pick", object="cube", seed=1, speed="fast", path=demo)
    args = ("export", "lerobot", str(demo), "--hand", str(hand), "--retargeter", "kinematic", "--no-video",
            "--out", str(tmp_path / "ds"))
    refused(t2r(*args, only_builtins=True))
    assert not (tmp_path / "ds").exists()
    result = t2r(*args, "--allow-outside", only_builtins=True)
    assert result.code == 0, result.err
    assert (tmp_path / "ds" / "meta" / "info.json").is_file()
    args = ("export", "foxglove", str(demo), "--hand", str(hand), "--retargeter", "kinematic", "--no-video",
            "--out", str(tmp_path / "fox"))
    refused(t2r(*args, only_builtins=True))
    assert t2r(*args, "--allow-outside", only_builtins=True).code == 0
    assert list((tmp_path / "fox").glob("*.foxglove.mcap"))

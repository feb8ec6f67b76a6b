"""``t2r collect`` as a first run meets it: with the viewer, recording starts by itself (``--wait-for-start`` waits
for the Start button); a source that ends before ``--duration`` or ``--episodes`` says so."""

from __future__ import annotations

import re

import pytest
from conftest import t2r
from test_collect import scripted_pick

from t2r_toolkit.demo.reader import read_demo


@pytest.fixture(scope="module")
def pick(tmp_path_factory):
    """2 s of a scripted pick, replayed in real time."""
    return scripted_pick(tmp_path_factory.mktemp("src") / "pick.mcap", seconds=2.0)


def test_with_the_viewer_the_episode_records_without_pressing_start(pick, tmp_path):
    """It recorded nothing unless Start was pressed, then exited 0 with "0 episode(s) kept"."""
    result = t2r("collect", "--port", "0", "--source", f"replay:{pick}", "--episodes", "1", "--out", str(tmp_path))
    assert result.code == 0, result.err
    assert "recording; Stop, Keep and Discard in the viewer, Ctrl-C to finish" in result.err
    assert result.out.startswith("episode 1: episode_001.mcap kept, ")  # viser's banner went to stderr
    assert f"1 episode(s) kept in {tmp_path} (stopped: sources ended)" in result.err
    demo = read_demo(tmp_path / "episode_001.mcap")
    assert demo.complete and len(demo["/collect/tick"]) > 10  # ~120 on an idle machine, fewer on a busy one


def test_wait_for_start_records_nothing_until_start_and_says_so(pick, tmp_path):
    result = t2r("collect", "--port", "0", "--source", f"replay:{pick}", "--out", str(tmp_path), "--wait-for-start")
    assert result.code == 0, result.err
    assert "press Start in the viewer to record an episode" in result.err
    assert "note: the sources ended before Start was pressed: no episode was recorded (--wait-for-start)" in result.err
    assert not list(tmp_path.glob("*.mcap"))


def test_wait_for_start_needs_the_viewer(tmp_path):
    result = t2r("collect", "--no-viewer", "--wait-for-start", "--out", str(tmp_path))
    assert result.code == 2
    assert result.err == ("error: --wait-for-start needs the viewer's Start button; drop --no-viewer or "
                          "--wait-for-start\n")


def test_a_source_that_ends_early_says_what_was_cut_short(pick, tmp_path):
    """--duration 10 and --episodes 3 on a 2 s source ended silently with one short episode."""
    result = t2r("collect", "--no-viewer", "--source", f"replay:{pick}", "--duration", "10", "--episodes", "3",
                 "--out", str(tmp_path), "--quiet")
    assert result.code == 0, result.err
    cut = re.search(r"note: the sources ended (\d+\.\d) s into episode 1, before its --duration 10 s\n", result.err)
    assert cut and 0 < float(cut.group(1)) < 2.5, result.err
    assert "note: the sources ended after 1 of the 3 episodes asked (--episodes)\n" in result.err
    assert result.err.endswith(f"1 episode(s) kept in {tmp_path} (stopped: sources ended)\n")


def test_the_help_names_the_collectors_own_defaults():
    from t2r_toolkit.collect import DEFAULT_RATE_HZ, DEFAULT_SOURCE

    text = " ".join(t2r("collect", "--help", env={"COLUMNS": "300"}).out.split())
    assert f"default {DEFAULT_SOURCE} (the simulated demonstrator)" in text
    assert f"Loop rate [Hz]; default {DEFAULT_RATE_HZ:g}." in text

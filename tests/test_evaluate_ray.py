"""``t2r eval DEMOS... --ray``: every demonstration a task on a local Ray instance with 2 CPUs; the same rows as the
in-process path, in the order given; an evaluation's error names the demonstration."""

from __future__ import annotations

import json

import pytest
from conftest import t2r

pytest.importorskip("ray", reason="the ray extra is not installed (pip install 't2r-toolkit[ray]')")

TIMINGS = ("retarget_ms", "reconstruct_ms")


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    from teacher.teacher_helpers import write_human_demo

    root = tmp_path_factory.mktemp("eval_ray")
    paths = [root / f"pick_cube_{seed}.mcap" for seed in (3, 1, 2)]  # not in name order: the order given is kept
    for seed, path in zip((3, 1, 2), paths):
        write_human_demo(path, seconds=0.5, seed=seed)
    return paths


def _rows(result) -> list[dict]:
    assert result.code == 0, result.err
    return [{k: v for k, v in row.items() if k not in TIMINGS} for row in json.loads(result.out)]


def test_eval_on_ray_gives_the_in_process_rows(demos, local_ray, tmp_path):
    here = _rows(t2r("eval", *map(str, demos), "--hand", "leap", "--json"))
    on_ray = t2r("eval", *map(str, demos), "--hand", "leap", "--json", "--ray", "auto", "--out", str(tmp_path))
    assert _rows(on_ray) == here
    assert [r["demo"] for r in here] == ["pick_cube_3", "pick_cube_1", "pick_cube_2", "all"]
    assert sum("frames evaluated" in line for line in on_ray.err.splitlines()) == 3
    assert [r["demo"] for r in json.loads((tmp_path / "metrics.json").read_text())["rows"]][:3] == \
        ["pick_cube_3", "pick_cube_1", "pick_cube_2"]


def test_an_evaluation_error_on_ray_names_the_demonstration(demos, local_ray):
    r = t2r("eval", str(demos[0]), "--hand", "leap", "--retargeter", "kinematic:nope", "--ray", "auto")
    assert r.code == 2 and r.err.strip().splitlines()[-1] == (
        "error: pick_cube_3.mcap: retargeter 'kinematic' takes no argument, got 'kinematic:nope'; known: kinematic, "
        "kinematic:contact, student, student:RUN, teacher:RUN"), r.err
    bad = demos[0].with_name("not_mcap.mcap")
    bad.write_text("not an MCAP file")
    r = t2r("eval", str(bad), str(demos[1]), "--hand", "leap", "--ray", "auto")
    assert r.code == 2 and r.err.strip().splitlines()[-1] == f"error: {bad}: not an MCAP file (bad magic bytes)"


def test_a_hand_file_given_by_path_travels_to_the_workers(demos, local_ray):
    from t2r_toolkit.plugins import get_plugins

    hand_file = get_plugins().hands.get("leap").file  # not looked up by name in the worker: the spec is sent
    here = _rows(t2r("eval", str(demos[1]), "--hand", str(hand_file), "--json"))
    assert _rows(t2r("eval", str(demos[1]), "--hand", str(hand_file), "--json", "--ray", "auto")) == here

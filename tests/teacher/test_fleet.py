"""A fleet of two tiny teachers: trained in turn, checkpoints selected on held-out demonstrations by object tracking,
teachers.json; a finished run skipped, an interrupted one resumed from its last checkpoint; bad fleet files."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from conftest import t2r
from teacher_helpers import write_human_demo

from t2r_toolkit.errors import ConfigError, T2RError
from t2r_toolkit.teacher.fleet import load_fleet, load_teachers, run_status, train_fleet
from t2r_toolkit.teacher.run import RunError, RunFolder
from t2r_toolkit.teacher.select import TRACKING, select_checkpoint, tracking_errors

FLEET = """
manifest = "out/teachers.json"

[[run]]
hand = "leap"
task = "pick"
object = "cube"
demos = "demos/train"
held_out = "demos/held_out"
test = ["demos/test/pick_cube_4.mcap"]
preset = "tiny"
iterations = 2
seed = 0
out = "runs/a"

[[run]]
name = "cube_no_tactile"
hand = "leap"
task = "pick"
object = "cube"
demos = ["demos/train/pick_cube_0.mcap"]
held_out = "demos/held_out"
preset = "tiny"
iterations = 3
seed = 1
no_tactile = true
out = "runs/b"
"""


class Recorder:
    """A `FleetProgress` that remembers what it was told and can interrupt a run at an iteration (Ctrl-C)."""

    def __init__(self, stop_at: tuple[str, int] | None = None):
        self.events, self.stop_at, self.current = [], stop_at, None

    def run_started(self, index, total, run, status):
        self.current = run.label
        self.events.append((run.label, status))

    def iteration(self, report):
        if self.stop_at == (self.current, report.iteration):
            raise KeyboardInterrupt

    def data(self, name, done, total):
        pass

    def selecting(self, done, total):
        pass

    def run_finished(self, index, total, run, entry):
        self.events.append((run.label, "done"))


@pytest.fixture(scope="module")
def fleet_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("fleet")
    for folder, seeds in (("train", (0, 1)), ("held_out", (2, 3)), ("test", (4,))):
        (root / "demos" / folder).mkdir(parents=True)
        for seed in seeds:
            write_human_demo(root / "demos" / folder / f"pick_cube_{seed}.mcap", seed=seed)
    (root / "fleet.toml").write_text(FLEET)
    return root


@pytest.fixture(scope="module")
def interrupted(fleet_dir):
    """The fleet trained once with the second run interrupted after its iteration 1 (of 0..2)."""
    fleet = load_fleet(fleet_dir / "fleet.toml")
    progress = Recorder(stop_at=("cube_no_tactile", 1))
    with pytest.raises(KeyboardInterrupt):
        train_fleet(fleet, progress=progress)
    return fleet, progress


@pytest.fixture(scope="module")
def finished(interrupted):
    fleet, _ = interrupted
    a = RunFolder(fleet.path("runs/a"))
    before = {p.name: p.stat().st_mtime_ns for _, p in a.checkpoints()}
    progress = Recorder()
    entries = train_fleet(fleet, progress=progress)
    return fleet, progress, entries, before


def test_an_interruption_keeps_the_finished_run_and_the_interrupted_ones_checkpoints(interrupted):
    fleet, progress = interrupted
    assert progress.events == [("leap_pick_cube", "new"), ("leap_pick_cube", "done"), ("cube_no_tactile", "new")]
    a, b = RunFolder(fleet.path("runs/a")), RunFolder(fleet.path("runs/b"))
    assert run_status(a, fleet.runs[0].config()) == "finished"
    # Ctrl-C during iteration 2 keeps iterations 0 and 1 (the tiny preset saves every iteration)
    assert [it for it, _ in b.checkpoints()] == [0, 1]
    assert run_status(b, fleet.runs[1].config()) == "interrupted"
    teachers = json.loads(fleet.manifest_path.read_text())
    assert [t["name"] for t in teachers["teachers"]] == ["leap_pick_cube"]  # written after each finished run


def test_the_fleet_resumes_skips_and_lists_the_selected_checkpoints(finished):
    fleet, progress, _, before = finished
    assert progress.events == [("leap_pick_cube", "finished"), ("leap_pick_cube", "done"),
                               ("cube_no_tactile", "interrupted"), ("cube_no_tactile", "done")]
    a, b = RunFolder(fleet.path("runs/a")), RunFolder(fleet.path("runs/b"))
    assert {p.name: p.stat().st_mtime_ns for _, p in a.checkpoints()} == before  # the finished run was not touched
    assert [it for it, _ in b.checkpoints()] == [0, 1, 2]
    assert [row["it"] for row in b.curves()] == [0, 1, 2]  # resumed from model_1, no iteration twice
    assert b.manifest()["progress"]["iterations_done"] == 3
    assert b.manifest()["settings"]["reward"]["tactile"] == 0.0 and b.manifest()["settings"]["seed"] == 1

    doc = json.loads(fleet.manifest_path.read_text())
    assert doc["format"] == "t2r.teachers/v1" and doc["fleet"] == "../fleet.toml"
    by_name = {t["name"]: t for t in doc["teachers"]}
    assert list(by_name) == ["leap_pick_cube", "cube_no_tactile"]
    t = by_name["leap_pick_cube"]
    assert (t["hand"], t["task"], t["object"]) == ("leap_right", "pick", "cube")
    assert t["run"] == "../runs/a" and t["checkpoint"] == f"../runs/a/model_{t['iteration']}.pt"
    assert [h["path"] for h in t["held_out"]] == ["../demos/held_out/pick_cube_2.mcap",
                                                  "../demos/held_out/pick_cube_3.mcap"]
    assert all(len(h["sha256"]) == 64 and h["frames"] == 44 for h in t["held_out"])
    assert t["test"] == ["../demos/test/pick_cube_4.mcap"]
    assert t["training"]["inputs"] == ["../demos/train/pick_cube_0.mcap", "../demos/train/pick_cube_1.mcap"]
    assert t["training"]["iterations"] == 2 and t["training"]["preset"] == "tiny"
    assert len(t["training"]["free_fraction"]) == 2 and t["training"]["stopped_by"] == "iterations"
    # the selection is the run's own selection.json: the lowest object-tracking score of its checkpoints
    sel = json.loads((a.path / "selection.json").read_text())
    assert t["selection"]["metric"] == sel["metric"] == TRACKING
    values = {c["it"]: c["value"] for c in sel["checkpoints"]}
    assert set(values) == {0, 1} and t["selection"]["value"] == min(values.values()) == values[t["iteration"]]
    # the reader makes the paths absolute again
    loaded = {e["name"]: e for e in load_teachers(fleet.manifest_path)}
    assert loaded["cube_no_tactile"]["checkpoint"] == str(fleet.manifest_path.parent.resolve()
                                                          / by_name["cube_no_tactile"]["checkpoint"])


def test_the_cli_on_a_finished_fleet_skips_every_run(finished, fleet_dir):
    fleet = finished[0]
    r = t2r("teach", "--fleet", str(fleet_dir / "fleet.toml"))
    assert r.code == 0, r.err
    assert "[1/2] leap_pick_cube (leap, pick/cube, preset tiny, seed 0): trained already, skipped" in r.err
    assert "[2/2] cube_no_tactile" in r.err and "fleet: 2/2 runs (100%)" in r.err
    lines = r.out.strip().splitlines()
    ckpt = fleet.path("runs/a").resolve()  # the path as the user can open it (absolute outside the working folder)
    assert lines[0].startswith(f"teacher pick/cube on leap_right: {ckpt}/model_") and "selected by object_tracking" \
        in lines[0]
    assert lines[-1] == f"teachers: {fleet.manifest_path}"
    combined = t2r("teach", "--fleet", str(fleet_dir / "fleet.toml"), "--preset", "cpu")
    assert combined.code == 2 and "--preset cannot be combined with it" in combined.err


def test_a_crash_between_checkpoints_resumes_from_the_last_one(finished, tmp_path):
    """Killed after iteration 2 was logged but before it was saved: the resumed run repeats iteration 2 once."""
    from teacher_helpers import leap

    from t2r_toolkit.teacher.config import preset
    from t2r_toolkit.teacher.train import train

    fleet = finished[0]
    run = tmp_path / "b"
    shutil.copytree(fleet.path("runs/b"), run)
    folder = RunFolder(run)
    folder.checkpoints()[-1][1].unlink()  # model_2.pt never written
    config = preset("tiny", iterations=3, seed=1, no_tactile=True)
    assert run_status(folder, config) == "interrupted"
    train(leap(), folder.data(), config, run, resume=True)
    assert [it for it, _ in folder.checkpoints()] == [0, 1, 2]
    assert [row["it"] for row in folder.curves()] == [0, 1, 2]


def test_held_out_demonstrations_must_not_be_training_inputs(finished):
    fleet = finished[0]
    with pytest.raises(RunError, match=r"must not be training inputs: pick_cube_0.mcap \(= training input pick_cube_0\)"):
        select_checkpoint(fleet.path("runs/a"), [fleet.path("demos/train/pick_cube_0.mcap")])


def test_tracking_errors_are_the_object_pose_against_its_demonstration(finished):
    from t2r_toolkit.teacher.policy import Teacher

    fleet = finished[0]
    teacher = Teacher.load(fleet.path("runs/a"))
    rollouts = teacher.rollouts()
    pos, rot = tracking_errors(rollouts, teacher.data)
    for r, p in zip(rollouts, pos):
        ref = next(d for d in teacher.data.demos if d.name == r.demo).object_pose
        assert p == pytest.approx(np.linalg.norm(r.object_pose[:, :3] - ref[:, :3], axis=1).mean())
    moved = [type(r)(r.demo, r.t, r.q_target, r.contact, r.forces, r.object_pose + [0.01, 0, 0, 0, 0, 0, 0],
                     r.reward, r.policy_ms) for r in rollouts]
    pos2, rot2 = tracking_errors(moved, teacher.data)
    assert np.all(pos2 <= pos + 0.01 + 1e-9) and np.any(pos2 != pos)
    np.testing.assert_allclose(rot2, rot)


def test_bad_fleet_files_fail_with_the_field(tmp_path):
    path = tmp_path / "fleet.toml"
    path.write_text(FLEET.replace('object = "cube"\ndemos = "demos/train"', 'object = "cub"\ndemos = "demos/train"'))
    with pytest.raises(ConfigError, match=r"fleet.toml: run\[0\].object: no object of task 'pick' named 'cub'"):
        load_fleet(path)
    path.write_text(FLEET.replace('preset = "tiny"\niterations = 2', 'preset = "fast"\niterations = 2'))
    with pytest.raises(ConfigError, match=r"run\[0\].preset: unknown preset 'fast'; expected one of paper, cpu, tiny"):
        load_fleet(path)
    path.write_text(FLEET.replace('out = "runs/b"', 'out = "runs/a"'))
    with pytest.raises(ConfigError, match=r"run\[1\].out: 'runs/a' is also run\[0\]'s"):
        load_fleet(path)
    path.write_text(FLEET.replace("seed = 1\n", "seed = 1\nlr = 3\n"))
    with pytest.raises(ConfigError, match=r"run\[1\].lr: unknown key; expected one of: name, hand, task"):
        load_fleet(path)
    path.write_text(FLEET.replace('held_out = "demos/held_out"\ntest', 'held_out = "demos/train"\ntest'))
    fleet = load_fleet(path)
    (tmp_path / "demos" / "train").mkdir(parents=True)
    write_human_demo(tmp_path / "demos" / "train" / "pick_cube_0.mcap", seconds=0.3)
    with pytest.raises(T2RError, match=r"demonstrations \(\*.mcap\)|no such demonstration file"):
        train_fleet(fleet)  # demos/test is missing: refused before any training
    assert not (tmp_path / "runs").exists()
    (tmp_path / "demos" / "test").mkdir()
    write_human_demo(tmp_path / "demos" / "test" / "pick_cube_4.mcap", seconds=0.3, seed=4)
    with pytest.raises(T2RError, match=r"demos and held_out share demonstration\(s\) pick_cube_0.mcap: split them"):
        train_fleet(fleet)
    assert not (tmp_path / "runs").exists()


def test_the_shipped_leap_fleet_covers_the_four_tasks():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    fleet = load_fleet(root / "benchmarks" / "fleets" / "leap_four_tasks.toml")
    assert fleet.root == root and fleet.manifest_path == root / "runs" / "leap_four_tasks" / "teachers.json"
    runs = fleet.runs
    assert {r.task for r in runs} == {"pick", "rotate", "wipe", "drawer"}
    assert len({r.object for r in runs if r.task == "pick"}) >= 2
    for r in runs:
        assert r.hand == "leap" and r.preset == "cpu" and r.test is not None
        # a fixed budget for every teacher (the manifest records where each curriculum stopped)
        assert len({r.demos, r.held_out, r.test}) == 3 and r.config().iterations == 150
    script = (root / "benchmarks" / "fleets" / "leap_four_tasks_demos.sh").read_text()
    for folder, seeds in (("train", "--seed 1 --count 4"), ("held_out", "--seed 5 --count 1"),
                          ("held_out", '--seed "$held" --count 1'), ("test", "--seed 7 --count 2")):
        assert f'{seeds} --out "$out/{folder}"' in script

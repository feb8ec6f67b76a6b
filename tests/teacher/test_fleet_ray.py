"""The two-run tiny fleet of test_fleet.py on a local Ray instance with 2 CPUs: every run a Ray task, the same
teachers.json as the sequential path, a worker killed mid-run resumed from its last checkpoint on the retry, a run
that keeps failing reported while the other finishes; and nothing imports Ray without --ray."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, t2r
from teacher_helpers import write_human_demo
from test_fleet import FLEET

from t2r_toolkit.teacher.fleet import load_fleet, train_fleet
from t2r_toolkit.teacher.run import RunFolder

ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install 't2r-toolkit[ray]')")
from t2r_toolkit.teacher.fleet_ray import train_fleet_ray


class KillOnce:
    """A worker's progress for one run (`WorkerProgress`): at ``iteration`` the first time, it records the run's
    checkpoints and kills its own worker process (as the OOM killer or a lost node would); the retry finds the
    marker and trains on."""

    def __init__(self, label: str, iteration: int, run: Path, marker: Path):
        self.label, self.at, self.run, self.marker = label, iteration, run, marker

    def __call__(self, run):
        return self if run.label == self.label else None

    def iteration(self, report):
        if report.iteration == self.at and not self.marker.exists():
            ckpts = {p.name: p.stat().st_mtime_ns for p in sorted(self.run.glob("model_*.pt"))}
            self.marker.write_text(json.dumps({"pid": os.getpid(), "checkpoints": ckpts}))
            os._exit(1)

    def data(self, name, done, total):
        pass

    def selecting(self, done, total):
        pass


def _fleet_copy(root: Path) -> Path:
    for folder, seeds in (("train", (0, 1)), ("held_out", (2, 3)), ("test", (4,))):
        (root / "demos" / folder).mkdir(parents=True)
        for seed in seeds:
            write_human_demo(root / "demos" / folder / f"pick_cube_{seed}.mcap", seed=seed)
    (root / "fleet.toml").write_text(FLEET)
    return root / "fleet.toml"


@pytest.fixture(scope="module")
def both(tmp_path_factory, local_ray):
    """The fleet's first run trained sequentially in one folder (the second's numbers would differ anyway: it is
    killed and resumed on Ray), the fleet on Ray in another, its second run's worker killed once."""
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # KillOnce travels to the workers by value
    seq = load_fleet(_fleet_copy(tmp_path_factory.mktemp("sequential")))
    train_fleet(seq, only=lambda run: run.label == "leap_pick_cube")
    on_ray = load_fleet(_fleet_copy(tmp_path_factory.mktemp("ray")))
    marker = on_ray.root / "killed.json"
    lines: list[str] = []
    outcome = train_fleet_ray(on_ray, max_retries=2, poll_s=0.5, say=lines.append,
                              worker_progress=KillOnce("cube_no_tactile", 1, on_ray.path("runs/b"), marker))
    return seq, on_ray, outcome, lines, marker


def _teachers(fleet) -> list[dict]:
    return json.loads(fleet.manifest_path.read_text())["teachers"]


def test_ray_writes_the_teachers_the_sequential_path_writes(both):
    seq, on_ray, outcome, lines, _ = both
    assert outcome.failed == []
    assert [e["name"] for e in outcome.entries] == ["leap_pick_cube", "cube_no_tactile"]
    assert outcome.entries == _teachers(on_ray)
    # the first run trained untouched in a Ray worker: the entry the sequential path wrote, number for number
    assert _teachers(on_ray)[0] == _teachers(seq)[0]
    # the second was killed and resumed: an entry like the first's, its own inputs and the iterations it was set
    b = _teachers(on_ray)[1]
    assert set(b) == set(_teachers(seq)[0]) and set(b["training"]) == set(_teachers(seq)[0]["training"])
    assert b["run"] == "../runs/b" and b["checkpoint"] == f"../runs/b/model_{b['iteration']}.pt"
    assert b["training"]["iterations"] == 3 and b["training"]["inputs"] == ["../demos/train/pick_cube_0.mcap"]
    assert b["test"] == [] and [h["path"] for h in b["held_out"]] == [h["path"] for h in _teachers(seq)[0]["held_out"]]
    assert lines[0] == ("[1/2] leap_pick_cube (leap, pick/cube, preset tiny, seed 0; 1 CPU, 0 GPU): training")
    assert lines[1].startswith("[2/2] cube_no_tactile (leap, pick/cube, preset tiny, seed 1; 1 CPU, 0 GPU)")
    assert any(line.startswith("  leap_pick_cube: ") for line in lines)  # the periodic line per running run
    assert sum("finished, checkpoint ../runs/" in line for line in lines) == 2


def test_a_killed_worker_is_retried_and_resumes_from_the_last_checkpoint(both):
    _, on_ray, _, lines, marker = both
    killed = json.loads(marker.read_text())
    retry = [line for line in lines if "cube_no_tactile: attempt 1 failed" in line]
    assert len(retry) == 1 and "retry 1/2, from its last checkpoint" in retry[0]
    b = RunFolder(on_ray.path("runs/b"))
    assert killed["checkpoints"]  # something to resume from
    after = {p.name: p.stat().st_mtime_ns for _, p in b.checkpoints()}
    assert {name: after[name] for name in killed["checkpoints"]} == killed["checkpoints"]  # kept, not retrained
    assert [it for it, _ in b.checkpoints()] == [0, 1, 2]
    assert [row["it"] for row in b.curves()] == [0, 1, 2]  # no iteration twice
    assert b.manifest()["progress"]["iterations_done"] == 3


def test_a_run_that_keeps_failing_is_reported_and_the_others_finish(both):
    _, on_ray, _, _, _ = both
    bad = FLEET.replace('held_out = "demos/held_out"\ntest', 'held_out = "demos/train"\ntest', 1)
    bad = bad.replace('manifest = "out/teachers.json"', 'manifest = "out/bad.json"')
    path = on_ray.root / "bad.toml"
    path.write_text(bad)
    r = t2r("teach", "--fleet", str(path), "--ray", "auto")  # this process has joined the local instance
    assert r.code == 1, r.err
    assert ("[1/2] leap_pick_cube: failed after 1 attempt(s): T2RError: fleet run 'leap_pick_cube': demos and "
            "held_out share demonstration(s) pick_cube_0.mcap, pick_cube_1.mcap") in r.err
    assert "error: 1 of 2 fleet runs failed: leap_pick_cube (1 attempt(s)): T2RError" in r.err
    assert "[2/2] cube_no_tactile: finished" in r.err  # trained already: selected and listed
    doc = json.loads((on_ray.root / "out" / "bad.json").read_text())
    assert [t["name"] for t in doc["teachers"]] == ["cube_no_tactile"]


def test_without_ray_nothing_imports_it():
    probe = ("import sys; import t2r_toolkit.cli.teach, t2r_toolkit.cli.evaluation, t2r_toolkit.teacher.fleet;"
             "from t2r_toolkit.cli import main; main(['teach', '--help']); main(['eval', '--help']);"
             "print('ray' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=REPO, check=True).stdout
    assert out.strip().splitlines()[-1] == "False"
    r = t2r("teach", "--hand", "leap", "--ray", "auto")
    assert r.code == 2 and "--ray runs a fleet's runs as Ray tasks: give it with --fleet FLEET.toml" in r.err

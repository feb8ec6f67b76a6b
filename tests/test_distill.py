"""Distillation end to end at the tiny scale: a fleet of one teacher, `t2r distill` (data with paired noise, the
run folder, early stopping, resume, the lock), ``student:RUN`` in `t2r eval`, and the bad inputs."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import t2r

sys.path.insert(0, str(Path(__file__).parent / "teacher"))
from teacher_helpers import leap, write_human_demo  # noqa: E402

from t2r_toolkit.distill.config import student_preset  # noqa: E402
from t2r_toolkit.distill.dataset import StudentData  # noqa: E402
from t2r_toolkit.distill.features import feature_size  # noqa: E402
from t2r_toolkit.errors import T2RError  # noqa: E402
from t2r_toolkit.teacher.fleet import load_fleet, train_fleet  # noqa: E402

FLEET = """
manifest = "teachers.json"

[[run]]
hand = "leap"
task = "pick"
object = "cube"
demos = "demos/train"
held_out = "demos/held_out"
test = "demos/test"
preset = "tiny"
iterations = 2
out = "runs/teacher"
"""


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    root = tmp_path_factory.mktemp("distill")
    for folder, seeds in (("train", (0, 1)), ("held_out", (2,)), ("test", (3,))):
        (root / "demos" / folder).mkdir(parents=True)
        for seed in seeds:
            write_human_demo(root / "demos" / folder / f"pick_cube_{seed}.mcap", seed=seed)
    (root / "fleet.toml").write_text(FLEET)
    train_fleet(load_fleet(root / "fleet.toml"))
    return root


@pytest.fixture(scope="module")
def student(fleet):
    r = t2r("distill", "--hand", "leap", "--teachers", str(fleet / "teachers.json"), "--out",
            str(fleet / "student"), "--preset", "tiny")
    assert r.code == 0, r.err
    return fleet / "student", r


def test_the_run_folder_holds_data_weights_curves_and_the_manifest(student):
    run, r = student
    assert f"--retargeter student:{run}" in r.out
    for name in ("manifest.json", "student_data.npz", "geometry_encoder.pt", "checkpoint.pt", "student.pt",
                 "curves.jsonl"):
        assert (run / name).is_file(), name
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["format"] == "t2r.student/v1" and manifest["hand"] == "leap_right"
    assert manifest["teachers"]["checkpoints"][0]["object"] == "pick/cube"
    assert manifest["progress"]["done"] and manifest["progress"]["epoch"] >= 1
    assert manifest["geometry_encoder"]["source"] == "shipped"
    curves = [json.loads(line) for line in (run / "curves.jsonl").read_text().splitlines()]
    assert [c["epoch"] for c in curves] == list(range(len(curves)))
    assert all(np.isfinite(c["val_loss"]) for c in curves)


def test_the_data_pairs_the_same_noise_on_input_and_target(student):
    run, _ = student
    data = StudentData.load(run / "student_data.npz")
    cfg = student_preset("tiny").data
    spec = leap()
    dof, K = spec.dof, len(spec.region_names)
    report = data.report["leap_pick_cube"]
    assert report["train"]["rollouts"] == 2 * cfg.rollouts_per_demo and report["val"]["demos"] == 1
    by_demo: dict[str, dict[int, object]] = {}
    for e in data.split("train"):
        demo, _, r = e.name.partition("#")
        by_demo.setdefault(demo, {})[int(r)] = e
        assert e.features.shape == (e.frames, feature_size(dof, K)) and e.target.shape == (e.frames, dof + 6)
        assert e.points.shape == (cfg.points, 3) and e.object == "pick/cube"
        assert not e.features[:, -1].any()  # c_H unmasked in the data; the dropout masks it in training
    assert set(by_demo) == {"pick_cube_0", "pick_cube_1"}
    for rolls in by_demo.values():
        clean, noisy = rolls[0], rolls[1]
        eps_in = noisy.features[:, :dof] - clean.features[:, :dof]
        eps_out = noisy.target[:, :dof] - clean.target[:, :dof]
        assert 0.03 < np.abs(eps_in).mean() < 0.3  # N(0, 0.1^2) per joint plus the walk (clipped at the limits)
        # the teacher's targets carry the same offset (its residual is small next to it): frame-wise paired
        inside = (np.abs(eps_in) > 1e-6)
        assert np.median(np.abs(eps_out - eps_in)[inside]) < 0.05
        np.testing.assert_array_equal(noisy.features[:, dof:], clean.features[:, dof:])  # base, object, touch


def test_the_student_runs_in_eval_with_its_contacts(student, fleet):
    run, _ = student
    test_demo = fleet / "demos" / "test" / "pick_cube_3.mcap"
    r = t2r("eval", str(test_demo), "--hand", "leap", "--retargeter", f"student:{run}", "--mode", "free", "--json")
    assert r.code == 0, r.err
    result = json.loads(r.out)
    assert "f1_pct" in json.dumps(result)


def test_the_student_streams_with_and_without_a_glove(student, fleet):
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.distill.retargeter import StudentRetargeter
    from t2r_toolkit.retarget.offline import run_retargeter, stream_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

    run, _ = student
    demo = prepare(fleet / "demos" / "test" / "pick_cube_3.mcap", 30.0, touch=True)
    geometry = task_object_geometry(scene_builder(demo.meta), "cube")
    spec = leap()
    for backend in ("torch", "torchscript", "onnx"):
        s = StudentRetargeter.load(spec, str(run), geometry, backend=backend)
        out = run_retargeter(s, demo)
        assert out.q.shape == (demo.frames, spec.dof) and np.isfinite(out.q_base).all()
        if backend == "torch":
            reference = out
        else:  # the exported graphs compute what the module does
            np.testing.assert_allclose(out.q, reference.q, atol=1e-4)
    s = build_retargeter(f"student:{run}", spec, geometry=geometry)
    untouched = stream_retargeter(s, demo.t, demo.keypoints, demo.wrist, object_poses=demo.object_pose,
                                 touch=np.zeros((demo.frames, 8), bool))
    assert np.isfinite(untouched.q).all()
    s.reset()
    from t2r_toolkit.retarget.contract import Observation
    from t2r_toolkit.types import HandMotionFrame

    frame = HandMotionFrame(t_device=0.0, t_host=0.0, wrist=demo.wrist[0], keypoints=demo.keypoints[0], side="right")
    first = s.push(Observation(0.0, frame))  # no object pose yet: the plain reference, said so
    assert first.reason == "no object pose yet" and first.contact is None
    target = s.push(Observation(1 / 30, frame, object_pose=demo.object_pose[0], touch=None))  # no glove: masked
    assert target.contact is not None and target.contact.shape == (8,) and "net_ms" in target.timing


def test_resume_continues_and_a_second_run_or_an_existing_folder_is_refused(student, fleet, tmp_path):
    from t2r_toolkit.distill.train import run_lock

    run, _ = student
    r = t2r("distill", "--hand", "leap", "--teachers", str(fleet / "teachers.json"), "--out", str(run),
            "--preset", "tiny")
    assert r.code == 2 and "already there: --resume to continue it" in r.err
    with run_lock(run):
        r = t2r("distill", "--hand", "leap", "--teachers", str(fleet / "teachers.json"), "--out", str(run),
                "--preset", "tiny", "--resume")
    assert r.code == 2 and "another `t2r distill` is training in this run folder" in r.err
    r = t2r("distill", "--hand", "leap", "--teachers", str(fleet / "teachers.json"), "--out", str(run),
            "--preset", "tiny", "--resume", "--seed", "3")
    assert r.code == 2 and "cannot resume with other settings" in r.err
    copy = tmp_path / "student"
    shutil.copytree(run, copy)
    before = json.loads((copy / "manifest.json").read_text())["progress"]["epoch"]
    r = t2r("distill", "--hand", "leap", "--teachers", str(fleet / "teachers.json"), "--out", str(copy),
            "--preset", "tiny", "--resume")
    assert r.code == 0, r.err
    assert json.loads((copy / "manifest.json").read_text())["progress"]["epoch"] == before  # already done


def test_bad_teachers_and_objects_are_one_line_errors(student, fleet, tmp_path):
    from t2r_toolkit.distill.geometry import object_points
    from t2r_toolkit.distill.retargeter import StudentRetargeter
    from t2r_toolkit.sim.objects import ObjectGeometry

    run, _ = student
    doc = json.loads((fleet / "teachers.json").read_text())
    other = dict(doc, teachers=[dict(doc["teachers"][0], hand="allegro_right")])
    (fleet / "other.json").write_text(json.dumps(other))
    r = t2r("distill", "--hand", "leap", "--teachers", str(fleet / "other.json"), "--out", str(tmp_path / "a"),
            "--preset", "tiny")
    assert r.code == 2 and "teachers for another hand than 'leap_right': leap_pick_cube (allegro_right)" in r.err
    missing = dict(doc, teachers=[dict(doc["teachers"][0], checkpoint="runs/teacher/model_99.pt")])
    (fleet / "missing.json").write_text(json.dumps(missing))
    r = t2r("distill", "--hand", "leap", "--teachers", str(fleet / "missing.json"), "--out", str(tmp_path / "b"),
            "--preset", "tiny")
    assert r.code == 2 and "no checkpoint" in r.err and "model_99.pt" in r.err
    r = t2r("distill", "--hand", "leap", "--teachers", str(tmp_path / "none.json"), "--out", str(tmp_path / "c"))
    assert r.code == 2 and "no teachers manifest" in r.err
    empty = ObjectGeometry("ghost", '<mujoco><worldbody><body name="ghost"/></worldbody></mujoco>')
    with pytest.raises(T2RError, match="has no geometry to sample points on"):
        object_points(empty, 16)
    with pytest.raises(T2RError, match="needs the object's geometry"):
        object_points(None, 16)
    with pytest.raises(T2RError, match="no student"):
        StudentRetargeter.load(leap(), str(tmp_path / "nothing"), empty)
    r = t2r("eval", str(fleet / "demos" / "test" / "pick_cube_3.mcap"), "--hand", "leap", "--retargeter",
            f"student:{tmp_path / 'nothing'}")
    assert r.code == 2 and "no student" in r.err and len(r.err.strip().splitlines()) == 1


def test_another_seed_trains_on_the_same_data(student, fleet, tmp_path):
    run, _ = student
    out = tmp_path / "seed1"
    r = t2r("distill", "--hand", "leap", "--teachers", str(fleet / "teachers.json"), "--out", str(out), "--preset",
            "tiny", "--seed", "1", "--data", str(run / "student_data.npz"))
    assert r.code == 0, r.err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["data_from"]["path"] == str(run / "student_data.npz") and manifest["settings"]["seed"] == 1
    assert (out / "student_data.npz").read_bytes() == (run / "student_data.npz").read_bytes()


def test_the_shipped_leap_student_runs_and_is_not_the_default(fleet):
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.distill.retargeter import shipped_student
    from t2r_toolkit.retarget import DEFAULT, default_for
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

    spec = leap()
    path = shipped_student(spec)
    assert path is not None and path.stat().st_size < 2_000_000
    side = json.loads(path.with_suffix(".json").read_text())
    assert side["default"] is False and default_for(spec) == DEFAULT == "kinematic:contact"
    demo = prepare(fleet / "demos" / "test" / "pick_cube_3.mcap", 30.0, touch=True)
    student = build_retargeter("student", spec, geometry=task_object_geometry(scene_builder(demo.meta), "cube"))
    out = run_retargeter(student, demo)
    assert out.q.shape == (demo.frames, spec.dof) and np.isfinite(out.q).all() and np.isfinite(out.q_base).all()

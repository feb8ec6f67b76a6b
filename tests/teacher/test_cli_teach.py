"""``t2r teach`` on demonstration files, ``t2r eval --retargeter teacher:RUN``, demonstrations that must be refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import t2r
from teacher_helpers import leap, write_human_demo

from t2r_toolkit.errors import T2RError
from t2r_toolkit.teacher.data import TeacherDataError, teacher_data_from_demos


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("demos")
    for seed in (0, 1):
        write_human_demo(root / f"pick_cube_{seed}.mcap", seed=seed)
    return root


@pytest.fixture(scope="module")
def run(demos, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "pick_cube"
    result = t2r("teach", "--hand", "leap", "--task", "pick", "--demos", str(demos), "--out", str(out),
                 "--preset", "tiny", "--iterations", "1")
    assert result.code == 0, result.err
    assert result.out.startswith("teacher pick/cube on leap_right: 1 iterations, 32 env steps in ")
    # progress in a pipe: one line per finished task (a rich bar on a terminal)
    assert "retargeting pick_cube_1.mcap: 44/44 frames (100%)\n" in result.err
    assert "PPO: 1/1 iterations (100%); reward " in result.err
    return out


def test_teach_writes_a_run_that_names_its_inputs(run, demos):
    manifest = json.loads((run / "manifest.json").read_text())
    assert [i["path"] for i in manifest["inputs"]] == [str(demos / "pick_cube_0.mcap"), str(demos / "pick_cube_1.mcap")]
    assert all(len(i["sha256"]) == 64 for i in manifest["inputs"]) and manifest["inputs"][0]["frames"] == 44
    assert (run / "model_0.pt").is_file() and (run / "rewards.png").is_file()
    assert manifest["settings"]["reference"] == "kinematic:contact"  # the object-aware kinematic reference, by default


def test_teach_refuses_an_existing_run_and_changed_settings_in_one_line(run, demos):
    again = t2r("teach", "--hand", "leap", "--task", "pick", "--demos", str(demos), "--out", str(run),
                "--preset", "tiny")
    assert again.code == 2 and again.err.strip().count("\n") == 0
    assert "already holds a teacher run: pass --resume" in again.err
    changed = t2r("teach", "--hand", "leap", "--task", "pick", "--demos", str(demos), "--out", str(run),
                  "--preset", "tiny", "--no-tactile", "--resume", "--iterations", "2")
    assert changed.code == 2 and "cannot resume with different settings: reward.tactile = 0.0 (the run has 1.0)" \
        in changed.err


def test_eval_runs_the_teacher_in_free_dynamics(run, demos):
    from t2r_toolkit.eval.evaluate import evaluate_demo

    path = demos / "pick_cube_0.mcap"
    ev = evaluate_demo(path, leap(), retargeter=f"teacher:{run}", mode="free")
    kin = evaluate_demo(path, leap(), mode="free")
    assert ev.mode == "free" and ev.frames == kin.frames == 44 and ev.robot.shape == (44, 8)
    assert ev.object_error is not None and ev.completion is not None
    np.testing.assert_array_equal(ev.human, kin.human)  # the same preference, scored the same way
    with pytest.raises(T2RError, match="evaluated in free dynamics"):
        evaluate_demo(path, leap(), retargeter=f"teacher:{run}")
    with pytest.raises(T2RError, match="no teacher checkpoint for object|not a teacher run"):
        evaluate_demo(path, leap(), retargeter=f"teacher:{run.parent / 'nothing'}", mode="free")
    # one checkpoint by name (RUN/model_<it>.pt); here the only one, so the same rollout
    named = evaluate_demo(path, leap(), retargeter=f"teacher:{run / 'model_0.pt'}", mode="free")
    np.testing.assert_array_equal(named.robot, ev.robot)
    with pytest.raises(T2RError, match="no such teacher checkpoint"):
        evaluate_demo(path, leap(), retargeter=f"teacher:{run / 'model_9.pt'}", mode="free")


def test_demonstrations_of_another_object_or_hand_are_refused(demos, tmp_path):
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for name in ("pick_cube_0.mcap", "pick_cube_1.mcap"):
        (mixed / name).write_bytes((demos / name).read_bytes())
    write_human_demo(mixed / "pick_sphere_0.mcap", object="sphere", seconds=0.3)
    with pytest.raises(TeacherDataError, match=r"several \(pick_cube_0.mcap: cube; pick_cube_1.mcap: cube; "
                                               r"pick_sphere_0.mcap: sphere\)"):
        teacher_data_from_demos(mixed, leap())
    with pytest.raises(TeacherDataError, match=r"another object than 'cube': pick_sphere_0.mcap \(sphere\)"):
        teacher_data_from_demos(mixed, leap(), object="cube")
    with pytest.raises(TeacherDataError, match="recorded for task 'pick', not 'rotate'"):
        teacher_data_from_demos(demos, leap(), task="rotate")
    left = tmp_path / "left"
    left.mkdir()
    write_human_demo(left / "pick_cube_left.mcap", side="left", seconds=0.3)
    with pytest.raises(TeacherDataError, match="recorded with the left hand, but 'leap_right' is a right hand"):
        teacher_data_from_demos(left, leap())
    (tmp_path / "empty").mkdir()
    with pytest.raises(TeacherDataError, match=r"empty: no demonstrations \(\*.mcap\) in this folder"):
        teacher_data_from_demos(tmp_path / "empty", leap())


def test_without_a_gpu_teach_defaults_to_the_cpu_preset_and_says_so(demos, tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU: the default is the paper preset")
    out = tmp_path / "run"
    r = t2r("teach", "--hand", "leap", "--task", "pick", "--demos", str(demos), "--out", str(out), "--iterations", "1")
    assert r.code == 0, r.err
    assert "no GPU (torch.cuda.is_available() is False): using the cpu preset" in r.err
    settings = json.loads((out / "manifest.json").read_text())["settings"]
    assert settings["preset"] == "cpu" and settings["env"]["num_envs"] == 32
    assert "T_f/T " in r.out  # where the curriculum ended
    missing = t2r("teach", "--hand", "leap", "--demos", str(demos))
    assert missing.code == 2 and "t2r teach needs --task, --out (or --fleet FLEET.toml)" in missing.err

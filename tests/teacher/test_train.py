"""Training with rsl-rl's runner on the tiny preset (seconds), the run folder, save/load/resume, rollouts export."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from teacher_helpers import data, leap, push_reference, reference

from t2r_toolkit.teacher.config import preset
from t2r_toolkit.teacher.export import export_rollouts
from t2r_toolkit.teacher.policy import Teacher
from t2r_toolkit.teacher.run import RunError, RunFolder, check_resume
from t2r_toolkit.teacher.train import train

TERMS = ("reward/object", "reward/tactile", "reward/action", "reward/total", "curriculum/free_fraction")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Two iterations of the tiny preset on two references (4 envs x 8 steps each)."""
    run = tmp_path_factory.mktemp("teacher") / "run"
    reports = []
    d = data(reference("still", T=12), push_reference(T=16))
    result = train(leap(), d, preset("tiny", iterations=2), run, progress=reports.append)
    return run, d, result, reports


def test_training_fills_the_run_folder(trained):
    run, d, result, reports = trained
    folder = RunFolder(run)
    manifest = folder.manifest()
    assert manifest["format"] == "t2r.teacher/v1"
    assert (manifest["hand"], manifest["task"], manifest["object"]) == ("leap_right", "pick", "cube")
    assert [i["name"] for i in manifest["inputs"]] == ["still", "push"]
    assert manifest["settings"]["preset"] == "tiny" and manifest["settings"]["reward"]["tactile"] == 1.0
    assert manifest["progress"]["iterations_done"] == 2 and manifest["progress"]["checkpoint"] == "model_1.pt"
    assert {"t2r_toolkit", "code_sha256"} <= set(manifest["code"]) and "rsl_rl" in manifest["libraries"]
    assert [it for it, _ in folder.checkpoints()] == [0, 1]
    state = json.loads(RunFolder.env_state_path(folder.latest_checkpoint()).read_text())
    assert state["iteration"] == 1 and len(state["curriculum"]["free_until"]) == 2
    curves = folder.curves()
    assert [row["it"] for row in curves] == [0, 1] and curves[-1]["env_steps"] == 2 * 4 * 8
    for row in curves:
        assert all(np.isfinite(row[k]) for k in TERMS)
        assert row["reward/total"] == pytest.approx(row["reward/object"] + row["reward/tactile"]
                                                    + row["reward/action"], abs=1e-5)
    assert Image.open(folder.png_path).size[0] > 0
    assert [r.iteration for r in reports] == [0, 1] and reports[-1].total == 2
    assert result.checkpoint.name == "model_1.pt" and result.env_steps == 64
    restored = folder.data()
    np.testing.assert_array_equal(restored.demos[1].q_base_ref, d.demos[1].q_base_ref)


def test_a_teacher_loads_its_policy_and_rolls_out_freely(trained, tmp_path):
    run = trained[0]
    teacher = Teacher.load(run)
    saved = torch.load(teacher.checkpoint, weights_only=False)["actor_state_dict"]
    for k, v in teacher.actor.state_dict().items():
        assert torch.equal(v, saved[k]), k
    rollouts = teacher.rollouts()
    assert [r.demo for r in rollouts] == ["still", "push"]
    assert rollouts[1].q_target.shape == (16, 22) and rollouts[1].contact.shape == (16, 8)
    again = teacher.rollouts()
    np.testing.assert_array_equal(rollouts[1].object_pose, again[1].object_pose)  # deterministic policy
    out = export_rollouts(teacher, tmp_path / "rollouts.npz", count=2, action_noise=0.1)
    with np.load(out) as z:
        header = json.loads(str(z["header"]))
        assert header["hand"] == "leap_right" and header["count"] == 2 and len(header["joints"]) == 16
        assert z["q_target"].shape == (4, 16, 22) and z["length"].tolist() == [12, 16, 12, 16]
        assert z["demo"].tolist() == ["still", "push", "still", "push"]
        for key in ("q_ref", "q_base_ref", "human_contact", "object_reference", "contact", "forces", "object_pose"):
            assert z[key].shape[:2] == (4, 16), key
        assert not np.array_equal(z["q_target"][1], z["q_target"][3])  # the noise made two different rollouts


def test_resume_continues_from_the_checkpoint(trained, tmp_path):
    import shutil

    run0 = trained[0]
    run = tmp_path / "run"
    shutil.copytree(run0, run)
    before = torch.load(RunFolder(run).latest_checkpoint(), weights_only=False)
    result = train(leap(), RunFolder(run).data(), preset("tiny", iterations=3), run, resume=True)
    folder = RunFolder(run)
    assert [it for it, _ in folder.checkpoints()] == [0, 1, 2] and result.iterations == 3
    assert [row["it"] for row in folder.curves()] == [0, 1, 2]
    assert folder.manifest()["progress"]["iterations_done"] == 3
    after = torch.load(folder.latest_checkpoint(), weights_only=False)
    assert after["iter"] == 2
    changed = [k for k in before["actor_state_dict"] if not torch.equal(before["actor_state_dict"][k],
                                                                      after["actor_state_dict"][k])]
    assert changed  # it trained on from the loaded weights
    with pytest.raises(RunError, match="already trained 3 iterations"):
        train(leap(), folder.data(), preset("tiny", iterations=3), run, resume=True)


def test_resuming_with_other_settings_or_inputs_is_refused(trained):
    run, d, _, _ = trained
    manifest = RunFolder(run).manifest()
    inputs = {i["name"]: i["sha256"] for i in manifest["inputs"]}
    check_resume(manifest, hand="leap_right", task="pick", inputs=inputs, config=preset("tiny", iterations=9), run=run)
    with pytest.raises(RunError, match=r"reward.tactile = 0.0 \(the run has 1.0\)"):
        check_resume(manifest, hand="leap_right", task="pick", inputs=inputs, config=preset("tiny", no_tactile=True),
                     run=run)
    with pytest.raises(RunError, match=r"curriculum.enabled = False .*env.num_envs = 32"):
        check_resume(manifest, hand="leap_right", task="pick", inputs=inputs,
                     config=preset("tiny", no_curriculum=True).changed(env={"num_envs": 32}), run=run)
    with pytest.raises(RunError, match="demonstrations changed push; added extra"):
        check_resume(manifest, hand="leap_right", task="pick", inputs={**inputs, "push": "0" * 64, "extra": "1"},
                     config=preset("tiny"), run=run)
    with pytest.raises(RunError, match="already holds a teacher run: pass --resume"):
        train(leap(), d, preset("tiny"), run)


def test_a_new_teacher_starts_at_the_reference():
    """A fresh network's outputs are of unit scale (a residual of a whole penalty-free range); shrunk, the
    deterministic teacher starts as the kinematic reference."""
    from rsl_rl.models import MLPModel

    from t2r_toolkit.teacher.config import CRITIC_GROUPS, POLICY_GROUPS
    from t2r_toolkit.teacher.env import TeacherEnv
    from t2r_toolkit.teacher.train import start_at_reference

    config = preset("tiny")
    env = TeacherEnv(leap(), data(push_reference(T=16)), config)
    actor_cfg = dict(config.runner_cfg()["actor"])
    actor_cfg.pop("class_name")
    torch.manual_seed(0)
    actor = MLPModel(env.get_observations(), {"actor": list(POLICY_GROUPS), "critic": list(CRITIC_GROUPS)}, "actor",
                     env.num_actions, **actor_cfg)
    obs = env.get_observations()
    with torch.no_grad():
        before = actor(obs).abs().max().item()
        start_at_reference(actor)
        after = actor(obs).abs().max().item()
    assert before > 0.05 and after <= 0.01 * before + 1e-6


def test_the_code_hash_covers_the_code_that_shapes_a_teachers_results(tmp_path, monkeypatch):
    """A change to the reference, the simulation or a task (not only teacher/*.py) changes the manifest's hash."""
    import shutil

    import t2r_toolkit
    from t2r_toolkit.teacher import run

    copy = tmp_path / "t2r_toolkit"
    shutil.copytree(Path(t2r_toolkit.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(t2r_toolkit, "__file__", str(copy / "__init__.py"))
    before = run.code_sha256()
    for part in ("reference/ik.py", "sim/handsim.py", "tasks/pick.py", "hands/leap/leap_right.toml"):
        path = copy / part
        original = path.read_bytes()
        path.write_bytes(original + b"\n# changed\n")
        assert run.code_sha256() != before, part
        path.write_bytes(original)
    assert run.code_sha256() == before
    (copy / "collect" / "view.py").write_bytes(b"# the live view does not shape a teacher\n")
    assert run.code_sha256() == before


def test_a_fixed_budget_records_where_the_curriculum_stopped(trained):
    run = trained[0]
    cur = RunFolder(run).manifest()["progress"]["curriculum"]
    assert cur["enabled"] and cur["stopped_by"] == "iterations" and len(cur["free_fraction"]) == 2
    assert trained[2].free_fraction == tuple(cur["free_fraction"]) and trained[2].stopped_by == "iterations"
    assert cur["complete"] == (min(cur["free_fraction"]) >= 1.0)


def _quick_curriculum(**changes):
    """The tiny preset with a curriculum that advances after every counted segment, by half a demonstration."""
    cfg = preset("tiny", iterations=1)
    return cfg.changed(curriculum={"initial": 0.1, "step": 0.5, "window": 1, "success_rate": 0.5,
                                   "min_free_frames": 1, **changes})


def test_extra_iterations_train_on_until_the_curriculum_is_complete(tmp_path):
    """A still hand and a resting cube: every free segment is controlled, so T_f reaches T within a few iterations
    of the 20 extra ones allowed, and training stops there."""
    config = _quick_curriculum(extra_iterations=20)
    result = train(leap(), data(reference("still", T=12)), config, tmp_path / "run")
    cur = RunFolder(tmp_path / "run").manifest()["progress"]["curriculum"]
    assert cur["complete"] and cur["free_fraction"] == [1.0] and cur["stopped_by"] == "curriculum complete"
    assert 1 < result.iterations < 21 and result.stopped_by == "curriculum complete"
    assert cur["complete_at_iteration"] is not None and cur["complete_at_iteration"] < result.iterations
    assert [row["it"] for row in RunFolder(tmp_path / "run").curves()] == list(range(result.iterations))


def test_extra_iterations_end_and_say_so_when_the_curriculum_cannot_finish(tmp_path):
    config = _quick_curriculum(extra_iterations=2, position_tolerance=1e-9)  # no segment is ever controlled
    result = train(leap(), data(reference("still", T=12)), config, tmp_path / "run")
    cur = RunFolder(tmp_path / "run").manifest()["progress"]["curriculum"]
    assert result.iterations == 3 and cur["stopped_by"] == "extra iterations spent" and not cur["complete"]
    assert cur["free_fraction"][0] < 1.0 and cur["complete_at_iteration"] is None
    with pytest.raises(RunError, match="already trained 3 iterations"):
        train(leap(), RunFolder(tmp_path / "run").data(), config, tmp_path / "run", resume=True)


def test_the_error_caps_are_the_curriculum_tolerances():
    """Adopted default (docs/teacher.md, the error caps): the object error saturates where the curriculum stops
    calling the object controlled."""
    from t2r_toolkit.teacher.config import CurriculumConfig, RewardConfig

    for name in ("paper", "cpu", "tiny"):
        cfg = preset(name)
        assert cfg.reward.position_error_cap == cfg.curriculum.position_tolerance == 0.05
        assert cfg.reward.rotation_error_cap == cfg.curriculum.rotation_tolerance == 0.52
    assert RewardConfig().position_error_cap == CurriculumConfig().position_tolerance

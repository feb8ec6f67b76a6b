"""Choosing a teacher's checkpoint for later use (distillation): by object tracking alone, on held-out demonstrations.

    selection = select_checkpoint("runs/pick_cube", "demos/pick_cube_held_out", spec)
    selection.checkpoint, selection.value        # the checkpoint with the smallest tracking error, and that error

Every checkpoint of the run rolls out deterministically in free dynamics (`Teacher.rollouts`) on the held-out
demonstrations: the run's hand, task and object, none of them a training input (refused by sha256). The score is
object tracking alone, without the tactile term (`TRACKING`):

    score = mean over demonstrations of  mean_t |p_t - p_ref,t| / tol_p  +  mean_t angle(q_t, q_ref,t) / tol_r

with the run's curriculum tolerances (5 cm, 30°), so an object kept at the edge of control costs 2 and one that
follows its demonstration exactly 0. Nothing a teacher is later reported on enters the choice: the reported
numbers (``t2r eval``'s F1, object error, completion) come from other demonstrations, or from the final
checkpoint of a fixed budget (``benchmarks/teacher_repro.py``).

The choice is written to ``RUN/selection.json`` (every checkpoint's score, the held-out files and their hashes);
the held-out references are kept in ``RUN/held_out_data.npz`` so a second selection does not retarget them again.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import quat_angle
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.jsonio import dumps
from t2r_toolkit.teacher.data import TeacherData, demo_files, file_sha256, teacher_data_from_demos
from t2r_toolkit.teacher.policy import Rollout, Teacher
from t2r_toolkit.teacher.run import RunError, RunFolder

TRACKING = "object_tracking"
"""The selection metric's name: normalised free-rollout object position + rotation error, lower is better."""
SELECTION = "selection.json"
HELD_OUT_DATA = "held_out_data.npz"


@dataclass(frozen=True)
class CheckpointScore:
    iteration: int
    checkpoint: Path
    value: float
    """`TRACKING` (dimensionless, lower is better)."""
    position_error_mm: float
    """Mean over the held-out demonstrations of the mean free-rollout object position error [mm]."""
    rotation_error_deg: float


@dataclass(frozen=True)
class Selection:
    run: Path
    metric: str
    checkpoint: Path
    iteration: int
    value: float
    held_out: tuple[dict, ...]
    """``{"name", "path", "sha256", "frames"}`` of each held-out demonstration."""
    scores: tuple[CheckpointScore, ...]

    def as_dict(self) -> dict:
        return {"metric": self.metric, "checkpoint": self.checkpoint.name, "iteration": self.iteration,
                "value": self.value, "held_out": list(self.held_out),
                "checkpoints": [{"it": s.iteration, "checkpoint": s.checkpoint.name, "value": s.value,
                                 "position_error_mm": s.position_error_mm, "rotation_error_deg": s.rotation_error_deg}
                                for s in self.scores]}


def tracking_errors(rollouts: Sequence[Rollout], data: TeacherData) -> tuple[np.ndarray, np.ndarray]:
    """(mean position error [m], mean rotation error [rad]) per rollout, against its demonstration's object pose."""
    refs = {d.name: d for d in data.demos}
    pos, rot = [], []
    for r in rollouts:
        ref = refs[r.demo].object_pose
        pos.append(float(np.linalg.norm(r.object_pose[:, :3] - ref[:, :3], axis=1).mean()))
        rot.append(float(quat_angle(r.object_pose[:, 3:], ref[:, 3:]).mean()))
    return np.asarray(pos), np.asarray(rot)


def score_teacher(teacher: Teacher, data: TeacherData) -> tuple[float, float, float]:
    """(`TRACKING` value, position error [mm], rotation error [deg]) of one checkpoint on ``data``."""
    cur = teacher.config.curriculum
    pos, rot = tracking_errors(teacher.rollouts(data), data)
    value = float(np.mean(pos / cur.position_tolerance + rot / cur.rotation_tolerance))
    return value, 1000 * float(pos.mean()), float(np.degrees(rot.mean()))


def held_out_data(run: RunFolder, demos, spec: HandSpec) -> TeacherData:
    """The held-out demonstrations' references for ``run`` (its hand, task, object, rate and reference), cached in
    the run folder; refuses a demonstration the run trained on."""
    files = demo_files(demos)
    manifest = run.manifest()
    trained = {i["sha256"]: i["name"] for i in manifest.get("inputs", [])}
    shas = {f: file_sha256(f) for f in files}
    overlap = [f"{f.name} (= training input {trained[s]})" for f, s in shas.items() if s in trained]
    if overlap:
        raise RunError(f"{run.path}: held-out demonstrations must not be training inputs: {', '.join(overlap)}")
    cache = run.path / HELD_OUT_DATA
    if cache.is_file():
        data = TeacherData.load(cache)
        if sorted(d.sha256 for d in data.demos) == sorted(shas.values()):
            return data
    config = run.config()
    data = teacher_data_from_demos(files, spec, task=manifest["task"], object=manifest["object"],
                                   rate_hz=config.env.rate_hz, reference=config.reference)
    data.save(cache)
    return data


def select_checkpoint(run: str | Path, held_out, spec: HandSpec | None = None, *,
                      progress=None) -> Selection:
    """Score every checkpoint of ``run`` on the ``held_out`` demonstrations (a folder or files) by object tracking
    and write ``RUN/selection.json``; ``progress(done, total)`` after each checkpoint."""
    folder = RunFolder(run)
    ckpts = folder.checkpoints()
    if not ckpts:
        raise RunError(f"{folder.path}: no checkpoint to select from (model_<it>.pt): train it first")
    teacher = Teacher.load(folder.path, ckpts[0][1])
    if spec is not None and spec.name != teacher.spec.name:
        raise T2RError(f"teacher {folder.path} drives hand {teacher.spec.name!r}, not {spec.name!r}")
    data = held_out_data(folder, held_out, teacher.spec)
    scores = []
    for k, (it, path) in enumerate(ckpts):
        value, pos_mm, rot_deg = score_teacher(teacher.at(path), data)
        scores.append(CheckpointScore(it, path, value, pos_mm, rot_deg))
        if progress is not None:
            progress(k + 1, len(ckpts))
    best = min(scores, key=lambda s: (s.value, -s.iteration))  # a tie goes to the later checkpoint
    selection = Selection(folder.path, TRACKING, best.checkpoint, best.iteration, best.value,
                          tuple({"name": d.name, "path": d.source, "sha256": d.sha256, "frames": d.frames}
                                for d in data.demos), tuple(scores))
    (folder.path / SELECTION).write_text(dumps(selection.as_dict(), indent=2) + "\n")
    return selection


def load_selection(run: str | Path) -> dict | None:
    """``RUN/selection.json`` as written by `select_checkpoint` (None when the run has none)."""
    path = Path(run) / SELECTION
    return json.loads(path.read_text()) if path.is_file() else None

"""The distillation data: the selected teachers re-rolled on their demonstrations with paired joint noise.

    data = build_dataset(load_teachers("runs/leap_four_tasks/teachers.json"), spec, cfg.data, progress=...)
    data.save(run / "student_data.npz"); StudentData.load(...)

For each teacher of the manifest (`t2r_toolkit.teacher.fleet.load_teachers`) at its selected checkpoint, and each
of its demonstrations (training: split ``train``; held-out: split ``val``, for early stopping only):

1. the plain kinematic reference of the hand motion (`kinematic`, what the student gets live) and, for held-out
   ones, the teacher's own reference (object-aware) are retargeted as `t2r eval` does;
2. ``rollouts_per_demo`` noise draws ε (T, dof): rollout 0 has none, the others an offset N(0, σ²) per joint plus a
   slow walk (`DataConfig`); ε is added to the teacher's reference and to the student's reference input alike
   (both clipped to the joint limits), so the pair keeps its frame-wise correspondence (paper appendix);
3. one batched free-dynamics rollout of the teacher (`Teacher.rollouts`): its joint targets and c_R are the
   student's targets; rollouts that lose the object (mean position error over ``max_object_error_m``) are dropped
   and counted, so the student never imitates a failed teacher.

The student's inputs are the tracked object pose of the demonstration (not the simulated one: live, the tracker
is all there is), c_H and the points of the object's surface in that demonstration's scene.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from t2r_toolkit.distill.config import DataConfig
from t2r_toolkit.distill.features import frame_features, object_in_base
from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec

log = logging.getLogger(__name__)
FORMAT = "t2r.student_data/v1"
SPLITS = ("train", "val")


class DistillDataError(T2RError):
    """Teachers or demonstrations that cannot make this student's data."""


@dataclass(frozen=True, eq=False)
class Episode:
    """One teacher rollout as (input, target) rows at the control rate."""

    name: str
    """``<demo>#<rollout>``"""
    teacher: str
    split: str
    """``train`` or ``val``"""
    object: str
    """``task/object``"""
    features: np.ndarray
    """(T, F) float32: `t2r_toolkit.distill.features` rows, c_H unmasked."""
    target: np.ndarray
    """(T, dof + 6) the teacher's joint targets (hand joints, then the base)."""
    contact: np.ndarray
    """(T, K) bool: c_R of the rollout."""
    points: np.ndarray
    """(P, 3) float32 [m] the object's surface in its own frame."""
    object_error_m: float
    """Mean position error of the simulated object against the demonstration over the rollout."""

    @property
    def frames(self) -> int:
        return len(self.features)


@dataclass(frozen=True, eq=False)
class StudentData:
    hand: str
    joints: tuple[str, ...]
    regions: tuple[str, ...]
    rate_hz: float
    episodes: tuple[Episode, ...]
    report: dict
    """Per teacher: demonstrations, rollouts kept and dropped per split."""

    def split(self, name: str) -> list[Episode]:
        return [e for e in self.episodes if e.split == name]

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        header = {"format": FORMAT, "hand": self.hand, "joints": list(self.joints), "regions": list(self.regions),
                  "rate_hz": self.rate_hz, "report": self.report,
                  "episodes": [{"name": e.name, "teacher": e.teacher, "split": e.split, "object": e.object,
                                "object_error_m": e.object_error_m} for e in self.episodes]}
        arrays = {"header": np.array(json.dumps(header))}
        for i, e in enumerate(self.episodes):
            for key in ("features", "target", "contact", "points"):
                arrays[f"{i}/{key}"] = getattr(e, key)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> StudentData:
        path = Path(path)
        if not path.is_file():
            raise DistillDataError(f"{path}: no student data file")
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            if header.get("format") != FORMAT:
                raise DistillDataError(f"{path}: not student data (format {header.get('format')!r})")
            episodes = tuple(Episode(**h, **{k: z[f"{i}/{k}"] for k in ("features", "target", "contact", "points")})
                             for i, h in enumerate(header["episodes"]))
        return cls(header["hand"], tuple(header["joints"]), tuple(header["regions"]), float(header["rate_hz"]),
                   episodes, header["report"])


@dataclass(frozen=True, eq=False)
class _Plain:
    """One demonstration as the student sees it live."""

    q: np.ndarray
    """(T, dof + 6) the plain kinematic reference."""
    object_base: np.ndarray
    """(T, 9) the tracked object in the reference's base frame."""
    touch: np.ndarray
    points: np.ndarray


def plain_inputs(path: str | Path, spec: HandSpec, *, rate_hz: float, points: int, seed: int = 0) -> tuple[_Plain, object]:
    """The student's inputs of a demonstration file (noise-free) and its `PreparedDemo`."""
    from t2r_toolkit.demo.format import DemoError
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.distill.geometry import object_points
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

    try:
        demo = prepare(path, rate_hz, touch=True, purpose="to distil a student")
    except DemoError as exc:
        raise DistillDataError(str(exc)) from None
    ref = run_retargeter(build_retargeter("kinematic", spec), demo)
    if ref.base_pose is None:
        raise DistillDataError(f"{path}: the hand motion has no wrist pose; the student drives a free wrist")
    geometry = task_object_geometry(scene_builder(demo.meta), demo.meta.object or "object")
    plain = _Plain(np.concatenate([ref.q, ref.q_base], axis=1), object_in_base(ref.base_pose, demo.object_pose),
                   demo.touch_on(spec), object_points(geometry, points, seed=seed))
    return plain, demo


def noise(rng: np.random.Generator, T: int, dof: int, cfg: DataConfig) -> np.ndarray:
    """(T, dof) [rad] one rollout's joint noise: an offset N(0, σ²) per joint plus a random walk."""
    offset = rng.normal(0.0, cfg.noise_std, dof)
    walk = np.cumsum(rng.normal(0.0, cfg.noise_walk_std, (T, dof)), axis=0)
    return offset[None] + walk


Progress = Callable[[str, int, int], None]
"""``progress(teacher, done, total)`` over a teacher's rollouts."""


def build_dataset(teachers: list[dict], spec: HandSpec, cfg: DataConfig, *, seed: int = 0,
                  progress: Progress | None = None) -> StudentData:
    """`StudentData` from the entries of a teachers manifest (`load_teachers`), all for ``spec``."""
    from t2r_toolkit.hands.model import build_hand
    from t2r_toolkit.teacher.data import TeacherData, reference_from_demo
    from t2r_toolkit.teacher.policy import Teacher

    if not teachers:
        raise DistillDataError("the teachers manifest lists no teachers")
    wrong = [f"{t['name']} ({t['hand']})" for t in teachers if t["hand"] not in (spec.name, *spec.aliases)]
    if wrong:
        raise DistillDataError(f"teachers for another hand than {spec.name!r}: {', '.join(wrong)}; distil one "
                               "student per hand from its own teachers")
    hand = build_hand(spec)
    lower, upper = hand.lower, hand.upper
    rng = np.random.default_rng(seed)
    dof, K = spec.dof, len(spec.region_names)
    episodes, report, rate = [], {}, None
    for entry in teachers:
        checkpoint = Path(entry["checkpoint"])
        if not checkpoint.is_file():
            raise DistillDataError(f"teacher {entry['name']!r}: no checkpoint {checkpoint} (train the fleet, or fix "
                                   "the manifest)")
        teacher = Teacher.load(entry["run"], checkpoint)
        data = teacher.data
        rate = data.rate_hz if rate is None else rate
        if abs(rate - data.rate_hz) > 1e-9:
            raise DistillDataError(f"teacher {entry['name']!r} runs at {data.rate_hz:g} Hz, the others at {rate:g}")
        refs = {"train": list(data.demos),
                "val": [reference_from_demo(h["path"], spec, rate_hz=rate, reference=teacher.config.reference)
                        for h in entry["held_out"]]}
        counts = {}
        for split in SPLITS:
            count = cfg.rollouts_per_demo if split == "train" else cfg.held_out_rollouts_per_demo
            noised, inputs = [], []
            for d in refs[split]:
                plain, _ = plain_inputs(d.source, spec, rate_hz=rate, points=cfg.points)
                if len(plain.q) != d.frames:
                    raise DistillDataError(f"{d.source}: {len(plain.q)} plain reference frames against the "
                                           f"teacher's {d.frames}")
                for r in range(count):
                    eps = np.zeros((d.frames, dof)) if r == 0 else noise(rng, d.frames, dof, cfg)
                    noised.append(replace(d, name=f"{d.name}#{r}", q_ref=np.clip(d.q_ref + eps, lower, upper)))
                    q_in = plain.q.copy()
                    q_in[:, :dof] = np.clip(q_in[:, :dof] + eps, lower, upper)
                    inputs.append((d, q_in, plain))
            if progress is not None:
                progress(entry["name"], 0, len(noised))
            rollouts = teacher.rollouts(replace(data, demos=tuple(noised)))
            kept = 0
            for roll, (d, q_in, plain) in zip(rollouts, inputs):
                error = float(np.linalg.norm(roll.object_pose[:, :3] - d.object_pose[:, :3], axis=1).mean())
                if error > cfg.max_object_error_m:
                    continue
                kept += 1
                episodes.append(Episode(roll.demo, entry["name"], split, f"{data.task}/{data.object}",
                                        frame_features(q_in, plain.object_base, plain.touch),
                                        roll.q_target.astype(np.float32), roll.contact.astype(bool), plain.points,
                                        error))
            counts[split] = {"demos": len(refs[split]), "rollouts": len(rollouts), "kept": kept}
            if progress is not None:
                progress(entry["name"], len(noised), len(noised))
        report[entry["name"]] = counts
        log.info("teacher %s: %s", entry["name"], counts)
    if not any(e.split == "train" for e in episodes):
        raise DistillDataError("every teacher rollout lost its object: no training data (check the teachers with "
                               "`t2r eval --retargeter teacher:RUN`)")
    return StudentData(spec.name, tuple(spec.joints), tuple(spec.region_names), float(rate), tuple(episodes), report)

"""What a teacher learns from: per demonstration, the robot-side reference, the object's trajectory, the human's
touch aligned to the hand's regions, and how to rebuild its scene.

    data = teacher_data_from_demos(paths, spec, task="pick")     # retargets each demonstration (mink IK)
    data.check(spec)                                             # hand, limits, shapes, finite values
    data.save(run / "teacher_data.npz"); TeacherData.load(...)

Every demonstration goes through the steps `t2r eval` uses (resample to ``rate_hz``, the frames where all streams
are valid, `demo_reference` with the free wrist (object-aware by default), `human_touch` -> `align_to_hand`), so a
teacher and the kinematic baseline (``t2r eval --retargeter kinematic:contact``) see the same reference. Tests and
other producers may build `TeacherData` from arrays directly.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.model import BASE_JOINTS
from t2r_toolkit.hands.spec import HandSpec

LIMIT_TOLERANCE = 1e-3
"""[rad or m] a reference may touch its joint range by this much (IK solutions sit on the boundary)."""
BASE_RANGE = np.array([2.0] * 3 + [2 * np.pi] * 3)
"""The floating base's joint ranges (`t2r_toolkit.hands.model._add_floating_base`): ±2 m, ±2π rad."""


class TeacherDataError(T2RError):
    """Demonstrations that cannot train this teacher (another object or hand, limits, shapes, NaN)."""


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class DemoReference:
    """One demonstration as the teacher uses it; all arrays have T rows on the control clock."""

    name: str
    t: np.ndarray
    """(T,) [s] from 0."""
    q_ref: np.ndarray
    """(T, dof) [rad] kinematic reference of the hand joints, in the hand file's order."""
    q_base_ref: np.ndarray
    """(T, 6) floating-base reference: slides x y z [m], hinges x y z [rad] (the hand is attached at the origin)."""
    object_pose: np.ndarray
    """(T, 7) [x y z qw qx qy qz] the demonstrated (tracked) object pose, world frame."""
    human_contact: np.ndarray
    """(T, K) bool: c_H, the human's touch in the hand's region order."""
    seed: int
    randomize: bool = True
    source: str = ""
    """The demonstration file it came from ('' when built from arrays)."""
    sha256: str = ""

    @property
    def frames(self) -> int:
        return len(self.t)

    @property
    def q_full(self) -> np.ndarray:
        """(T, dof + 6): hand joints then base joints, the action order."""
        return np.concatenate([self.q_ref, self.q_base_ref], axis=1)


@dataclass(frozen=True, eq=False)
class TeacherData:
    """The frozen input of one teacher: several demonstrations of one object of one task, for one hand."""

    hand: str
    task: str
    object: str
    regions: tuple[str, ...]
    rate_hz: float
    demos: tuple[DemoReference, ...] = field(default_factory=tuple)

    def check(self, spec: HandSpec) -> None:
        """Raise `TeacherDataError` unless every demonstration fits ``spec``: names, shapes, finite, in limits."""
        from t2r_toolkit.hands.model import build_hand

        where = f"teacher data for {self.object!r} ({self.task})"
        if not self.demos:
            raise TeacherDataError(f"{where}: no demonstrations")
        if self.hand not in (spec.name, *spec.aliases):
            raise TeacherDataError(f"{where}: the references were made for hand {self.hand!r}, not {spec.name!r}: "
                                   f"build the teacher data for {spec.name!r}")
        if tuple(self.regions) != tuple(spec.region_names):
            raise TeacherDataError(f"{where}: human contacts are aligned to regions {list(self.regions)}, hand "
                                   f"{spec.name!r} has {spec.region_names}")
        hand = build_hand(spec)
        lower, upper = hand.lower, hand.upper
        K, dof = len(spec.region_names), spec.dof
        for d in self.demos:
            T = d.frames
            if T < 2:
                raise TeacherDataError(f"{d.name}: {T} frame(s); a teacher needs at least 2")
            shapes = {"t": (d.t.shape, (T,)), "q_ref": (d.q_ref.shape, (T, dof)),
                      "q_base_ref": (d.q_base_ref.shape, (T, 6)),
                      "object_pose": (d.object_pose.shape, (T, 7)), "human_contact": (d.human_contact.shape, (T, K))}
            for name, (got, want) in shapes.items():
                if got != want:
                    raise TeacherDataError(f"{d.name}: {name} has shape {got}, expected {want}")
            for name in ("t", "q_ref", "q_base_ref", "object_pose"):
                bad = ~np.isfinite(getattr(d, name))
                if bad.any():
                    frame = int(np.argwhere(bad)[0][0])
                    raise TeacherDataError(f"{d.name}: {name} is not finite at frame {frame}")
            if np.any(np.diff(d.t) <= 0):
                raise TeacherDataError(f"{d.name}: timestamps must increase")
            out = (d.q_ref < lower - LIMIT_TOLERANCE) | (d.q_ref > upper + LIMIT_TOLERANCE)
            if out.any():
                frame, j = (int(x) for x in np.argwhere(out)[0])
                raise TeacherDataError(
                    f"{d.name}: the reference leaves the joint limits at frame {frame}: joint {spec.joints[j]!r} = "
                    f"{d.q_ref[frame, j]:.4f}, range [{lower[j]:.4f}, {upper[j]:.4f}] ({int(out.any(axis=1).sum())} "
                    f"frame(s) out of range); fix the retargeting or the hand file's limits")
            base_out = np.abs(d.q_base_ref) > BASE_RANGE
            if base_out.any():
                frame, j = (int(x) for x in np.argwhere(base_out)[0])
                raise TeacherDataError(f"{d.name}: the base reference leaves its range at frame {frame}: "
                                       f"{BASE_JOINTS[j]} = {d.q_base_ref[frame, j]:.3f} (range ±{BASE_RANGE[j]:.3f})")
            norms = np.linalg.norm(d.object_pose[:, 3:], axis=1)
            if np.any(np.abs(norms - 1) > 1e-3):
                raise TeacherDataError(f"{d.name}: object_pose quaternions must be unit (wxyz)")

    @property
    def lengths(self) -> np.ndarray:
        return np.array([d.frames for d in self.demos])

    def save(self, path: str | Path) -> Path:
        """One ``.npz`` with every array and a JSON header."""
        path = Path(path)
        header = {"hand": self.hand, "task": self.task, "object": self.object, "regions": list(self.regions),
                  "rate_hz": self.rate_hz,
                  "demos": [{"name": d.name, "seed": d.seed, "randomize": d.randomize, "source": d.source,
                             "sha256": d.sha256} for d in self.demos]}
        arrays = {"header": np.array(json.dumps(header))}
        for i, d in enumerate(self.demos):
            for name in ("t", "q_ref", "q_base_ref", "object_pose", "human_contact"):
                arrays[f"{i}/{name}"] = getattr(d, name)
        np.savez_compressed(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> TeacherData:
        path = Path(path)
        if not path.is_file():
            raise TeacherDataError(f"{path}: no teacher data file")
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            demos = tuple(DemoReference(name=h["name"], seed=int(h["seed"]), randomize=bool(h["randomize"]),
                                        source=h["source"], sha256=h["sha256"],
                                        **{k: z[f"{i}/{k}"] for k in ("t", "q_ref", "q_base_ref", "object_pose",
                                                                        "human_contact")})
                          for i, h in enumerate(header["demos"]))
        return cls(hand=header["hand"], task=header["task"], object=header["object"],
                   regions=tuple(header["regions"]), rate_hz=float(header["rate_hz"]), demos=demos)


def demo_files(demos: str | Path | Sequence[str | Path]) -> list[Path]:
    """The ``.mcap`` files of a folder (sorted), or the given files; none is an error."""
    if isinstance(demos, (str, Path)):
        root = Path(demos)
        if root.is_dir():
            files = sorted(root.glob("*.mcap"))
            if not files:
                raise TeacherDataError(f"{root}: no demonstrations (*.mcap) in this folder")
            return files
        demos = [root]
    files = [Path(p) for p in demos]
    for p in files:
        if not p.is_file():
            raise TeacherDataError(f"{p}: no such demonstration file")
    if not files:
        raise TeacherDataError("no demonstrations given")
    return files


def _object_of(demo, task) -> str:
    from t2r_toolkit.demo.metadata import DemoMetadata

    return task.object_config(DemoMetadata.of(demo).object)[0]


def reference_from_demo(path: str | Path, spec: HandSpec, *, rate_hz: float = 30.0, raw=None,
                        reference: str = "kinematic:contact", progress: Callable[[int, int], None] | None = None
                        ) -> DemoReference:
    """The `DemoReference` of one demonstration file (``raw``: its `Demo`, when already read), with the registered
    retargeter ``reference`` (`TeacherConfig.reference`) run as `t2r eval` runs it."""
    from t2r_toolkit.demo.format import DemoError
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter, retargeter_needs
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

    path = Path(path)
    try:
        demo = prepare(path if raw is None else raw, rate_hz, touch=True, purpose="to train a teacher")
    except DemoError as exc:
        raise TeacherDataError(str(exc)) from None
    side = demo.raw["/human/keypoints"].meta.get("side", spec.side)
    if side != spec.side:
        raise TeacherDataError(f"{path}: recorded with the {side} hand, but {spec.name!r} is a {spec.side} hand")
    meta = demo.meta
    if meta.hand is not None and meta.hand not in (spec.name, *spec.aliases):
        raise TeacherDataError(f"{path}: recorded for hand {meta.hand!r}, not {spec.name!r}")
    if meta.seed is None:
        raise TeacherDataError(f"{path}: metadata lacks 'seed': the task scene cannot be rebuilt")
    needs = retargeter_needs(reference)
    geometry = task_object_geometry(scene_builder(meta), meta.object or "object") if needs.object_geometry else None
    ref = run_retargeter(build_retargeter(reference, spec, geometry=geometry), demo, progress=progress)
    t = demo.t
    return DemoReference(name=path.stem, t=t - t[0], q_ref=ref.q, q_base_ref=ref.q_base, object_pose=demo.object_pose,
                         human_contact=demo.touch_on(spec), seed=meta.seed, randomize=meta.randomize,
                         source=str(path), sha256=file_sha256(path) if path.is_file() else "")


def teacher_data_from_demos(demos: str | Path | Sequence[str | Path], spec: HandSpec, *, task: str | None = None,
                            object: str | None = None, rate_hz: float = 30.0, reference: str = "kinematic:contact",
                            progress: Callable[[str, int, int], None] | None = None) -> TeacherData:
    """`TeacherData` from demonstration files: all of one task and one object (``object=None``: the demos')."""
    from t2r_toolkit.demo.reader import read_demo
    from t2r_toolkit.tasks import get_task

    files = demo_files(demos)
    refs, seen, raws = [], {}, {}
    for path in files:
        raws[path] = raw = read_demo(path)
        demo_task = raw.metadata.get("task")
        if demo_task is None:
            raise TeacherDataError(f"{path}: metadata lacks 'task': the task scene cannot be rebuilt")
        if task is not None and str(demo_task) != task:
            raise TeacherDataError(f"{path}: recorded for task {demo_task!r}, not {task!r}")
        seen[path] = (str(demo_task), _object_of(raw, get_task(str(demo_task))))
    tasks = {t for t, _ in seen.values()}
    objects = {o for _, o in seen.values()}
    if len(tasks) > 1:
        raise TeacherDataError("one teacher per task and object; the demonstrations are of tasks "
                               + ", ".join(sorted(tasks)))
    wanted = object if object is not None else (next(iter(objects)) if len(objects) == 1 else None)
    if wanted is None:
        listing = "; ".join(f"{p.name}: {o}" for p, (_, o) in seen.items())
        raise TeacherDataError(f"one teacher per object; the demonstrations show several ({listing}): "
                               "put each object's demonstrations in their own folder")
    wrong = [f"{p.name} ({o})" for p, (_, o) in seen.items() if o != wanted]
    if wrong:
        raise TeacherDataError(f"demonstrations recorded for another object than {wanted!r}: {', '.join(wrong)}")
    for path in files:
        cb = None if progress is None else (lambda done, total, _p=path: progress(_p.name, done, total))
        refs.append(reference_from_demo(path, spec, rate_hz=rate_hz, raw=raws[path], reference=reference, progress=cb))
    data = TeacherData(hand=spec.name, task=next(iter(tasks)), object=wanted, regions=tuple(spec.region_names),
                       rate_hz=rate_hz, demos=tuple(refs))
    data.check(spec)
    return data

"""A teacher as a retargeter (``teacher:RUN`` or ``teacher:RUN/model_<it>.pt``): offline, it needs the whole
demonstration (its reference ahead of the current frame) and rolls its policy out in free dynamics."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from t2r_toolkit.demo.prepare import PreparedDemo
from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.retarget.contract import Needs, Progress, RetargetResult
from t2r_toolkit.teacher.policy import Rollout, Teacher


class TeacherRetargeter:
    """`t2r eval --retargeter teacher:RUN`: the teacher's closed-loop targets on a demonstration of its object."""

    needs = Needs(object_pose=True, object_geometry=True, human_touch=True, future=True)

    def __init__(self, teacher: Teacher, run: Path):
        self.teacher, self.run, self.spec = teacher, run, teacher.spec

    @classmethod
    def load(cls, spec: HandSpec, argument: str | None) -> TeacherRetargeter:
        run = Path(str(argument))
        teacher = Teacher.load(run.parent, run) if run.suffix == ".pt" else Teacher.load(run)
        if spec.name != teacher.spec.name:
            raise T2RError(f"teacher {run} drives hand {teacher.spec.name!r}, not {spec.name!r}")
        return cls(teacher, run)

    def retarget_prepared(self, demo: PreparedDemo, *, progress: Progress | None = None) -> RetargetResult:
        """The rollout on ``demo``: on a training demonstration the very reference the teacher learned residuals on,
        otherwise its reference retargeted now."""
        from t2r_toolkit.tasks import get_task
        from t2r_toolkit.teacher.data import file_sha256, reference_from_demo

        teacher, run, spec = self.teacher, self.run, self.spec
        meta = demo.meta
        obj = get_task(meta.task).object_config(meta.object)[0] if meta.task else None
        if (meta.task, obj) != (teacher.data.task, teacher.data.object):
            raise T2RError(f"{meta.source}: a {meta.task}/{obj} demonstration, but teacher {run} is for "
                           f"{teacher.data.task}/{teacher.data.object}")
        if abs(demo.rate_hz - teacher.data.rate_hz) > 1e-9:
            rate = teacher.data.rate_hz
            raise T2RError(f"teacher {run} runs at {rate:g} Hz: evaluate it with --rate {rate:g}")
        path = demo.raw.path
        sha = file_sha256(path) if path is not None and Path(path).is_file() else None
        known = [d for d in teacher.data.demos if sha and d.sha256 == sha and d.frames == demo.frames]
        ref = known[0] if known else reference_from_demo(path or "demo", spec, rate_hz=demo.rate_hz, raw=demo.raw,
                                                         reference=teacher.config.reference)
        if ref.frames != demo.frames:
            raise T2RError(f"{meta.source}: {ref.frames} reference frames against {demo.frames} evaluated frames")
        rollout: Rollout = teacher.rollouts(replace(teacher.data, demos=(ref,)))[0]
        dof, T = spec.dof, demo.frames
        return RetargetResult(hand=spec.name, joints=tuple(spec.joints), t=np.asarray(demo.t, float),
                              q=rollout.q_target[:, :dof], base_pose=None, q_base=rollout.q_target[:, dof:],
                              status=np.array(["ok"] * T), reasons=(None,) * T, error_m=np.full(T, np.nan),
                              ms=rollout.policy_ms)

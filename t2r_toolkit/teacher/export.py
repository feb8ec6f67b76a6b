"""A teacher's rollouts for the distillation stage, and a teacher as a retargeter for `t2r eval`.

    export_rollouts("runs/pick_cube", "pick_cube_rollouts.npz", count=10, action_noise=0.1)

The ``.npz`` holds R rollouts padded to the longest (``length`` says how many rows are real), per step:

- human side (the student's inputs): ``q_ref`` (R, T, dof) and ``q_base_ref`` (R, T, 6) the kinematic reference
  of the human motion, ``human_contact`` (R, T, K) c_H, ``object_reference`` (R, T, 7) the tracked object pose;
- teacher side (its targets): ``q_target`` (R, T, dof + 6), ``contact`` (R, T, K) c_R, ``forces`` (R, T, K) [N],
  ``object_pose`` (R, T, 7) the simulated object, ``reward`` (R, T);
- ``t`` (R, T) [s], ``length`` (R,), ``demo`` (R,) names, and ``header``: JSON with hand, joints, regions, task,
  object, rate, the run and its checkpoint.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.teacher.policy import Rollout, Teacher


def export_rollouts(run: str | Path | Teacher, out: str | Path, *, count: int = 1, action_noise: float = 0.0,
                    seed: int = 0) -> Path:
    """Roll the teacher out ``count`` times per demonstration (free dynamics) and write them to ``out`` (.npz)."""
    teacher = run if isinstance(run, Teacher) else Teacher.load(run)
    out = Path(out)
    if out.suffix != ".npz":
        raise T2RError(f"{out}: rollouts are written as .npz")
    rollouts = teacher.rollouts(count=count, action_noise=action_noise, seed=seed)
    data = teacher.data
    by_name = {d.name: d for d in data.demos}
    R, T = len(rollouts), max(len(r.t) for r in rollouts)

    def stack(get, shape, dtype=float):
        arr = np.zeros((R, T, *shape), dtype)
        for i, r in enumerate(rollouts):
            v = get(r)
            arr[i, :len(v)] = v
        return arr

    dof, K = teacher.spec.dof, len(data.regions)
    arrays = {
        "t": stack(lambda r: r.t, ()),
        "q_ref": stack(lambda r: by_name[r.demo].q_ref, (dof,)),
        "q_base_ref": stack(lambda r: by_name[r.demo].q_base_ref, (6,)),
        "human_contact": stack(lambda r: by_name[r.demo].human_contact, (K,), bool),
        "object_reference": stack(lambda r: by_name[r.demo].object_pose, (7,)),
        "q_target": stack(lambda r: r.q_target, (dof + 6,)),
        "contact": stack(lambda r: r.contact, (K,), bool),
        "forces": stack(lambda r: r.forces, (K,)),
        "object_pose": stack(lambda r: r.object_pose, (7,)),
        "reward": stack(lambda r: r.reward, ()),
        "length": np.array([len(r.t) for r in rollouts]),
        "demo": np.array([r.demo for r in rollouts]),
    }
    header = {"format": "t2r.teacher_rollouts/v1", "hand": data.hand, "joints": list(teacher.spec.joints),
              "base_joints": ["base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz"],
              "regions": list(data.regions), "task": data.task, "object": data.object, "rate_hz": data.rate_hz,
              "run": str(teacher.run.path), "checkpoint": teacher.checkpoint.name, "count": count,
              "action_noise": action_noise, "seed": seed}
    np.savez_compressed(out, header=np.array(json.dumps(header)), **arrays)
    return out


def teacher_reference(run: str | Path, raw, spec, *, t: np.ndarray, rate_hz: float):
    """`t2r eval --retargeter teacher:RUN`: the teacher's closed-loop targets on demonstration ``raw`` (a `Demo`)
    in free dynamics, as a `RetargetResult` on the frames ``t`` that `evaluate_demo` scores."""
    from dataclasses import replace

    from t2r_toolkit.retarget.offline import RetargetResult
    from t2r_toolkit.tasks import get_task
    from t2r_toolkit.teacher.data import file_sha256, reference_from_demo

    run = Path(run)
    teacher = Teacher.load(run.parent, run) if run.suffix == ".pt" else Teacher.load(run)  # RUN or RUN/model_<it>.pt
    meta = raw.metadata
    task = str(meta.get("task"))
    obj = get_task(task).object_config(meta.get("object"))[0] if meta.get("task") else None
    if (task, obj) != (teacher.data.task, teacher.data.object):
        raise T2RError(f"{raw.path or 'demo'}: a {task}/{obj} demonstration, but teacher {run} is for "
                       f"{teacher.data.task}/{teacher.data.object}")
    if spec.name != teacher.spec.name:
        raise T2RError(f"teacher {run} drives hand {teacher.spec.name!r}, not {spec.name!r}")
    if abs(rate_hz - teacher.data.rate_hz) > 1e-9:
        rate = teacher.data.rate_hz
        raise T2RError(f"teacher {run} runs at {rate:g} Hz: evaluate it with --rate {rate:g}")
    sha = file_sha256(raw.path) if raw.path is not None and Path(raw.path).is_file() else None
    known = [d for d in teacher.data.demos if sha and d.sha256 == sha and d.frames == len(t)]
    # a training demonstration: the very reference the teacher learned residuals on; otherwise retarget it now
    ref = known[0] if known else reference_from_demo(raw.path or "demo", spec, rate_hz=rate_hz, raw=raw,
                                                     reference=teacher.config.reference)
    if ref.frames != len(t):
        raise T2RError(f"{raw.path or 'demo'}: {ref.frames} reference frames against {len(t)} evaluated frames")
    rollout: Rollout = teacher.rollouts(replace(teacher.data, demos=(ref,)))[0]
    dof = spec.dof
    T = len(t)
    return RetargetResult(hand=spec.name, joints=tuple(spec.joints), t=np.asarray(t, float),
                          q=rollout.q_target[:, :dof], base_pose=None, q_base=rollout.q_target[:, dof:],
                          status=np.array(["ok"] * T), reasons=(None,) * T, error_m=np.full(T, np.nan),
                          ms=rollout.policy_ms)

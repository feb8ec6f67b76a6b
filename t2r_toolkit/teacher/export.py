"""A teacher's rollouts for the distillation stage.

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
from t2r_toolkit.teacher.policy import Teacher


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

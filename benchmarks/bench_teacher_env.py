"""Teacher environment throughput against the raw `mujoco.batch.Batch` physics of the same scene, in one run.

    python benchmarks/bench_teacher_env.py --demo DEMO.mcap [--envs 32 200]     (or --data teacher_data.npz)

The same workload twice: `TeacherEnv.step` with random residual actions (std 0.8, the initial policy's) for a
whole demonstration from frame 0, and a bare `Batch` of the same scene and N started from the env's initial
state, replaying the ctrl the env wrote at every control step (and, in the curriculum's guided regime, the same
object holds before every physics step) with nothing else around it. Both trajectories are bit-identical (checked),
so the ratio of their times is the env's overhead (residuals, rewards, observations, checks, torch interface).
Regimes: ``free`` (``--no-curriculum``) and ``curriculum_start`` (T_f held at 10 %: the other frames are held on
the reference). Repeats are interleaved so that load from other processes hits both alike; the ratio uses the
fastest repeat of each (the least disturbed), medians are reported beside it.
Results: ``benchmarks/results/teacher_env.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import mujoco.batch
import numpy as np
import torch

from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.teacher.config import CurriculumConfig, preset
from t2r_toolkit.teacher.curriculum import GuidedToFree
from t2r_toolkit.teacher.data import TeacherData, teacher_data_from_demos
from t2r_toolkit.teacher.env import TeacherEnv

OUT = Path(__file__).parent / "results" / "teacher_env.json"


def run_env(env: TeacherEnv, actions: list[torch.Tensor], record: bool = False):
    """Time ``env.step`` over ``actions`` from frame 0 (the same start state every time)."""
    ids = np.arange(env.num_envs)
    env.curriculum.load_state_dict(env._bench_curriculum)  # the same T_f every run (the env may advance it)
    env._reset(ids, np.zeros(env.num_envs, np.int64))
    start = env.physics.batch.state.copy()
    log = []
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
        if record:
            log.append((env._ctrl.copy(), env.last.guided.copy(), env._ref_obj_q[env.demo, env.last.frame].copy()))
    wall = time.perf_counter() - t0
    return wall, start, log, env._qpos.copy()


def run_raw(env: TeacherEnv, start: np.ndarray, log: list) -> tuple[float, np.ndarray]:
    """Time a bare Batch replaying the env's ctrl (and holds) from the same state."""
    b = mujoco.batch.Batch(env.model, env.num_envs, nthread=env.config.env.threads)
    if len(env.models) > 1:
        b.set_models([env.models[d] for d in env.demo])
    qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    b.bind("sensordata")  # the env reads it every step: the raw loop copies it out too
    b.state[:] = start
    k, oq, ov = env.substeps, env.scene.object_qadr, env.scene.object_vadr
    t0 = time.perf_counter()
    for c, guided, held in log:
        ctrl[:] = c
        if not guided.any():
            b.step(nstep=k)
            continue
        if not guided.all():
            b.step(ids=~guided, nstep=k)
        rows = np.flatnonzero(guided)[:, None]
        for _ in range(k):
            qpos[rows, oq] = held[guided]
            qvel[rows, ov] = 0.0
            b.step(ids=guided, nstep=1)
        qpos[rows, oq] = held[guided]
        qvel[rows, ov] = 0.0
    return time.perf_counter() - t0, qpos.copy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", type=Path, help="a demonstration (.mcap) or a folder of them, of one object")
    ap.add_argument("--data", type=Path, help="a teacher_data.npz (instead of --demo)")
    ap.add_argument("--envs", type=int, nargs="+", default=[32, 200])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0)
    args = ap.parse_args()
    spec = get_plugins().hands.get("leap")
    data = TeacherData.load(args.data) if args.data else teacher_data_from_demos(args.demo, spec)
    torch.set_num_threads(1)
    steps = int(data.lengths.min()) - 2  # no env reaches its last frame: no resets inside the timed part
    rows = []
    for N in args.envs:
        cfg = preset("cpu").changed(env={"num_envs": N, "threads": args.threads, "random_start": False})
        gen = torch.Generator().manual_seed(N)
        actions = [0.8 * torch.randn(N, 22, generator=gen) for _ in range(steps)]
        row = {"num_envs": N, "control_steps": steps, "substeps": None}
        for regime, cur in (("free", GuidedToFree(data.lengths, CurriculumConfig(enabled=False))),
                            ("curriculum_start", GuidedToFree(data.lengths, CurriculumConfig(window=10**9)))):
            env = TeacherEnv(spec, data, cfg, curriculum=cur)
            env._bench_curriculum = env.curriculum.state_dict()
            row["substeps"] = env.substeps
            _, start, log, q_env = run_env(env, actions, record=True)
            env_t, raw_t = [], []
            for _ in range(args.repeats):
                env_t.append(run_env(env, actions)[0])
                t, q_raw = run_raw(env, start, log)
                raw_t.append(t)
            physics = steps * env.substeps * N
            guided = float(np.mean([g.mean() for _, g, _ in log]))
            row[regime] = {
                "bit_identical": bool(np.array_equal(q_env, q_raw)),
                "guided_fraction": round(guided, 3),
                "raw_physics_steps_per_s": physics / min(raw_t),
                "env_physics_steps_per_s": physics / min(env_t),
                "env_steps_per_s": steps * N / min(env_t),
                "ratio": min(raw_t) / min(env_t),
                "ratio_of_medians": float(np.median(raw_t)) / float(np.median(env_t)),
                "raw_s": [round(x, 3) for x in raw_t], "env_s": [round(x, 3) for x in env_t],
            }
        rows.append(row)
        print(json.dumps(row))
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"benchmark": "teacher_env", "hand": spec.name, "task": data.task,
                               "object": data.object, "demos": [d.name for d in data.demos],
                               "threads": args.threads or os.cpu_count(),
                               "cpu": platform.processor() or platform.machine(),
                               "load_avg_at_end": os.getloadavg()[0], "results": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()

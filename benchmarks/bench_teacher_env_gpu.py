"""The teacher env on MuJoCo Warp (``env.backend = "warp"``) against the raw MuJoCo Warp step rate of the same scene,
at 1k-8k worlds on one GPU, in one short command (a few minutes: kernel compilation, then 30 timed steps per size):

    python benchmarks/bench_teacher_env_gpu.py                       # 1024 2048 4096 8192 worlds on cuda
    python benchmarks/bench_teacher_env_gpu.py --device cpu --worlds 4 --steps 20     # a smoke run on a CPU

Per world count N, after ``--warmup`` steps, timed one control step at a time (each ends in a device sync):

- ``env``: `TeacherEnv.step` with random residual actions (std 0.8, the initial policy's), random episode starts
  and the curriculum's start (T_f at 10 %: most frames hold the object on its reference), so resets, holds,
  rewards and observations are all in it;
- ``raw``: ``mujoco_warp.step`` of the same model and N worlds, a control step's worth of physics steps (the env's
  substeps) replayed as one captured graph (CUDA graph; Warp's CPU graph on a CPU), from the env's state,
  nothing around it.

Reported: control steps/s (env: N / median step time) and physics steps/s (x substeps) of both, medians and p95
of the step times, and the ratio env/raw (the env's overhead: host mirrors, numpy rewards and observations).
MuJoCo Playground's LEAP cube reorientation (MJX/Warp) is the public anchor for raw rates of a LEAP hand.
Results: ``benchmarks/results/teacher_env_gpu.json`` (``--out``). Without a CUDA device (and no ``--device cpu``) it
stops at once, saying so.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent / "results" / "teacher_env_gpu.json"


def _stop(message: str) -> None:
    print(f"bench_teacher_env_gpu: {message}", file=sys.stderr)
    raise SystemExit(2)


def _check(device: str):
    """warp and mujoco_warp, and a CUDA device where one is asked for: checked before anything slow."""
    missing = [n for n in ("warp", "mujoco_warp") if importlib.util.find_spec(n) is None]
    if missing:
        _stop(f"{', '.join(missing)} not installed: pip install 't2r-toolkit[warp]'")
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # not the banner and a line per module loaded
    wp.init()
    if device.startswith("cuda") and wp.get_cuda_device_count() == 0:
        _stop("no CUDA device (Warp sees no NVIDIA GPU or driver); run on a GPU machine, or pass --device cpu "
              "--worlds 4 --steps 20 for a smoke run")
    return wp


def _data(args, spec):
    from t2r_toolkit.teacher.data import TeacherData, teacher_data_from_demos

    if args.data:
        return TeacherData.load(args.data)
    if args.demo:
        return teacher_data_from_demos(args.demo, spec)
    from t2r_toolkit.synth import synthesize

    with tempfile.TemporaryDirectory() as tmp:  # a synthetic pick of the cube, as the CPU benchmark's
        path = Path(tmp) / "pick_cube_0.mcap"
        synthesize("pick", object="cube", seed=0, speed="fast", path=path)
        return teacher_data_from_demos(path, spec)


def _stats(times: list[float], n: int, substeps: int) -> dict:
    t = np.asarray(times)
    med, p95 = float(np.median(t)), float(np.percentile(t, 95))
    return {"step_ms_median": 1e3 * med, "step_ms_p95": 1e3 * p95, "control_steps_per_s": n / med,
            "control_steps_per_s_p95": n / p95, "physics_steps_per_s": n * substeps / med}


def bench_env(env, steps: int, warmup: int, seed: int) -> list[float]:
    import torch

    gen = torch.Generator().manual_seed(seed)
    times = []
    for k in range(warmup + steps):
        a = 0.8 * torch.randn(env.num_envs, env.num_actions, generator=gen)
        t0 = time.perf_counter()
        env.step(a)  # ends reading the device's state back: synchronous
        if k >= warmup:
            times.append(time.perf_counter() - t0)
    return times


def bench_raw(wp, env, steps: int, warmup: int) -> list[float]:
    """``mujoco_warp.step`` x substeps of the env's model and worlds, from its state, as one graph per control
    step."""
    import mujoco_warp as mjw

    physics = env.physics
    m, d = physics.model, physics.data
    k = env.substeps
    with wp.ScopedDevice(physics.device):
        with wp.ScopedCapture() as capture:  # Warp captures on its CPU device too
            for _ in range(k):
                mjw.step(m, d)
        graph = capture.graph
        times = []
        for i in range(warmup + steps):
            t0 = time.perf_counter()
            if graph is not None:
                wp.capture_launch(graph)
            else:
                for _ in range(k):
                    mjw.step(m, d)
            wp.synchronize()
            if i >= warmup:
                times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, nargs="+", default=[1024, 2048, 4096, 8192])
    ap.add_argument("--steps", type=int, default=30, help="timed control steps per world count")
    ap.add_argument("--warmup", type=int, default=3, help="untimed control steps first (graph capture, caches)")
    ap.add_argument("--device", default="cuda", help="cuda (default), cuda:N, or cpu (a smoke run)")
    ap.add_argument("--demo", type=Path, help="a demonstration or a folder of them (default: a synthetic pick)")
    ap.add_argument("--data", type=Path, help="a teacher_data.npz (instead of --demo)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    wp = _check(args.device)
    import mujoco_warp as mjw

    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.teacher.config import CurriculumConfig, preset
    from t2r_toolkit.teacher.curriculum import GuidedToFree
    from t2r_toolkit.teacher.env import TeacherEnv

    spec = get_plugins().hands.get("leap")
    data = _data(args, spec)
    rows = []
    for n in args.worlds:
        cfg = preset("paper").changed(env={"num_envs": n, "backend": "warp", "warp": {"device": args.device}})
        t0 = time.perf_counter()
        env = TeacherEnv(spec, data, cfg, curriculum=GuidedToFree(data.lengths, CurriculumConfig(window=10**9)))
        built = time.perf_counter() - t0
        env_t = bench_env(env, args.steps, args.warmup, seed=n)
        raw_t = bench_raw(wp, env, args.steps, args.warmup)
        row = {"worlds": n, "substeps": env.substeps, "build_s": round(built, 1), "env": _stats(env_t, n, env.substeps),
               "raw": _stats(raw_t, n, env.substeps)}
        row["env_over_raw"] = row["env"]["control_steps_per_s"] / row["raw"]["control_steps_per_s"]
        rows.append(row)
        print(json.dumps(row), flush=True)
        del env
    device = wp.get_device(args.device)
    out = {"benchmark": "teacher_env_gpu", "device": args.device, "device_name": device.name,
           "mujoco_warp": mjw.__version__, "warp": wp.__version__, "hand": spec.name, "task": data.task,
           "object": data.object, "demos": [d.name for d in data.demos], "steps": args.steps, "warmup": args.warmup,
           "cpu": platform.processor() or platform.machine(), "results": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()

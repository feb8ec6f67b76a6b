"""The student's latency per frame on this CPU: one thread, batch 1, H frames; side by side in one run.

    python benchmarks/bench_student.py                                  # untrained nets of the cpu preset's shape
    python benchmarks/bench_student.py --student runs/student            # + a trained student's whole push()

Part 1, the network alone (`StudentNet`, random weights: latency does not depend on them) for each width and each
backend: plain torch (inference mode), TorchScript (traced, frozen), ONNX Runtime (one intra-op thread). Part 2,
with ``--student`` (or the shipped LEAP student): `StudentRetargeter.push` on a synthetic pick demonstration, which
adds the plain kinematic reference (mink IK) and the feature row, per backend. Medians, p95 and p99 in ms;
writes ``benchmarks/results/student_latency.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from t2r_toolkit.distill.config import ModelConfig
from t2r_toolkit.distill.features import feature_size
from t2r_toolkit.distill.model import StudentNet
from t2r_toolkit.distill.retargeter import BACKENDS, _Onnx, _Torch

ROOT = Path(__file__).resolve().parents[1]


def stats(ms: list[float]) -> dict:
    a = np.asarray(ms)
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
            "p99_ms": float(np.percentile(a, 99)), "n": len(a)}


def time_calls(fn, n: int, warmup: int = 50) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(1e3 * (time.perf_counter() - t0))
    return out


def network(widths: list[int], n: int, dof: int = 16, K: int = 8) -> list[dict]:
    rows = []
    F = feature_size(dof, K)
    for width in widths:
        cfg = ModelConfig(width=width, feedforward=2 * width)
        net = StudentNet(F, dof + 6, K, cfg).eval()
        x, g = np.random.default_rng(0).normal(size=(1, cfg.history, F)).astype(np.float32), np.zeros((1, 32), np.float32)
        params = sum(p.numel() for p in net.parameters())
        for backend in BACKENDS:
            run = _Onnx(net, F, 32) if backend == "onnx" else _Torch(net, F, 32, script=backend == "torchscript")
            rows.append({"part": "network", "width": width, "parameters": params, "backend": backend,
                         **stats(time_calls(lambda: run(x, g), n))})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def whole_push(student: str | None, n_repeat: int) -> list[dict]:
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.distill.retargeter import StudentRetargeter, shipped_student
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.retarget.contract import Observation
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry
    from t2r_toolkit.synth.runner import synthesize

    spec = get_plugins().hands.get("leap")
    path = student or shipped_student(spec)
    if path is None:
        return []
    import tempfile

    from t2r_toolkit.types import HandMotionFrame

    with tempfile.TemporaryDirectory() as tmp:
        demo_path = Path(tmp) / "pick_cube_7.mcap"
        synthesize("pick", object="cube", seed=7, path=demo_path)
        demo = prepare(demo_path, 30.0, touch=True)
    geometry = task_object_geometry(scene_builder(demo.meta), "cube")
    touch = demo.touch_on(spec)
    rows = []
    for backend in BACKENDS:
        s = StudentRetargeter.load(spec, str(path), geometry, backend=backend)
        total, net = [], []
        for _ in range(n_repeat):
            s.reset()
            for k in range(demo.frames):
                frame = HandMotionFrame(t_device=float(demo.t[k]), t_host=float(demo.t[k]), wrist=demo.wrist[k],
                                        keypoints=demo.keypoints[k], side=spec.side)
                target = s.push(Observation(float(demo.t[k]), frame, object_pose=demo.object_pose[k], touch=touch[k]))
                if k >= 5:
                    total.append(target.timing["total_ms"])
                    net.append(target.timing["net_ms"])
        rows.append({"part": "push", "student": str(path), "backend": backend, "frames": len(total),
                     "total": stats(total), "network": stats(net)})
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--widths", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--student", default=None)
    ap.add_argument("--repeat", type=int, default=3, help="passes over the demonstration for the whole push")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "student_latency.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    import os

    doc = {"threads": torch.get_num_threads(), "load_1min": os.getloadavg()[0],
           "network": network(args.widths, args.calls), "push": whole_push(args.student, args.repeat)}
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()

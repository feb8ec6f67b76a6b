"""The IK's two cold starts side by side on LEAP: ``search`` (the default: many seeds) and ``fast`` (the seed table,
falling back to the search where it leaves fingers penetrating or just short), in one run.

    python benchmarks/bench_cold_start.py [--out benchmarks/results/cold_start.json]

- **human inputs**: cold starts (a reset, then one frame) every 20 frames of two random motions of the toolkit's
  human hand (free wrist at the origin) and every 20 usable frames of the noisy tracking stream of
  ``tests/test_reacquisition.py``: the thread's CPU time of the cold-start frame, how often ``fast`` fell back to
  the search, and the keypoint error (each finger's weighted RMS, summed over the fingers) on the cold-start frame
  and over the 30 warm frames after it (a finger left on a worse branch stays there while tracking);
- **reachable targets**: 60 random LEAP joint poses through FK and back (collision off, fixed and free wrist):
  cold starts that end every fingertip within 1 mm, and the largest fingertip error;
- **evaluation**: `t2r eval --mode free` of ``kinematic`` and ``kinematic:contact`` on 12 synthetic LEAP
  demonstrations (pick, rotate, wipe, drawer; seeds 1-3): pooled F1 and mean completion.

The mode is switched by replacing the solver's cold-start dispatch (`LevenbergMarquardt._cold_solve`) for the run,
since `t2r eval` builds its retargeters with the default options.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from t2r_toolkit.eval.evaluate import evaluate_demo  # noqa: E402
from t2r_toolkit.eval.metrics import aggregate  # noqa: E402
from t2r_toolkit.geometry import invert, matrix_to_pose, pose_to_matrix  # noqa: E402
from t2r_toolkit.jsonio import write_json  # noqa: E402
from t2r_toolkit.plugins import get_plugins  # noqa: E402
from t2r_toolkit.reference import solver  # noqa: E402
from t2r_toolkit.reference.ik import KinematicReference  # noqa: E402
from t2r_toolkit.reference.options import RetargetOptions  # noqa: E402
from t2r_toolkit.retarget.contract import Observation  # noqa: E402
from t2r_toolkit.retarget.kinematic import KinematicRetargeter  # noqa: E402
from t2r_toolkit.synth import synthesize  # noqa: E402
from t2r_toolkit.synth.human.hand import random_motion  # noqa: E402
from t2r_toolkit.types import HandMotionFrame  # noqa: E402
from tests.test_reacquisition import noisy_stream  # noqa: E402
from tests.test_reference import random_pose, robot_keypoints  # noqa: E402

MODES = ("fast", "search")
FOLLOW = 30
"""Warm frames scored after each cold start."""
_search = solver.LevenbergMarquardt._search_cold_solve
_fallbacks = [0]


def _counted_search(self, targets):
    _fallbacks[0] += 1
    return _search(self, targets)


def _use(mode: str) -> None:
    """Every reference built from now on cold-starts with ``mode``."""
    solver.LevenbergMarquardt._cold_solve = (solver.LevenbergMarquardt._fast_cold_solve if mode == "fast"
                                             else _search)


def stats(values) -> dict:
    v = np.asarray(values, float)
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "mean": float(v.mean()),
            "max": float(v.max()), "n": len(v)}


def finger_error_sum_mm(retargeter: KinematicRetargeter) -> float:
    ref = retargeter.reference
    return 1e3 * float(ref._finger_errors(ref._targets).sum())  # the solver's own per-finger objective


def human_inputs(mode: str) -> dict:
    streams = {}
    for name in ("motion_1", "motion_2", "noisy"):
        if name == "noisy":
            t, keypoints, wrists, _ = noisy_stream(seed=0)
            usable = [k for k in range(len(t) - FOLLOW - 1) if np.isfinite(keypoints[k:k + FOLLOW + 1]).all()]
            starts = usable[:500:20]
        else:
            keypoints = random_motion(int(name[-1]), 620)
            t = np.arange(len(keypoints)) / 30.0
            wrists = np.tile([0, 0, 0, 1.0, 0, 0, 0], (len(keypoints), 1))
            starts = list(range(0, 580, 20))
        r = KinematicRetargeter("leap", RetargetOptions(cold_start=mode))

        def push(k: int) -> None:
            r.push(Observation(float(t[k]), HandMotionFrame(t_device=t[k], t_host=t[k], wrist=wrists[k],
                                                            keypoints=keypoints[k])))

        cpu, cold_err, follow_err = [], [], []
        _fallbacks[0] = 0
        for s in starts:
            r.reset()
            c0 = time.thread_time()
            push(s)
            cpu.append(1e3 * (time.thread_time() - c0))
            cold_err.append(finger_error_sum_mm(r))
            errs = []
            for k in range(s + 1, s + 1 + FOLLOW):
                push(k)
                errs.append(finger_error_sum_mm(r))
            follow_err.append(float(np.mean(errs)))
        streams[name] = {"cold_starts": len(starts), "cpu_ms": stats(cpu),
                         "searched": _fallbacks[0] if mode == "fast" else len(starts),
                         "cold_error_sum_mm": stats(cold_err), "follow_error_sum_mm": stats(follow_err)}
        print(f"  {mode:6s} {name:8s} cpu median {np.median(cpu):5.1f} ms, searched {streams[name]['searched']:2d} "
              f"of {len(starts)}, error after 30 frames {np.mean(follow_err):5.1f} mm", flush=True)
    return streams


def reachable(mode: str) -> dict:
    spec = get_plugins().hands.get("leap_right")
    tips = [r for r, kp in enumerate(spec.keypoints) if kp.human in (4, 8, 12, 16, 20)]
    out = {}
    for wrist in ("fixed", "free"):
        ref = KinematicReference(spec, RetargetOptions(wrist=wrist, cold_start=mode, scale=1.0, pinch=False,
                                                       collision=False, lowpass_cutoff_hz=0.0))
        rng = np.random.default_rng(3)
        errors = []
        for _ in range(60):
            pts, kp = robot_keypoints(ref, rng.uniform(ref.hand.lower, ref.hand.upper))
            T_world_wrist = pose_to_matrix(random_pose(rng)) if wrist != "fixed" else np.eye(4)
            ref.reset()
            ref.step(kp, matrix_to_pose(T_world_wrist) if wrist != "fixed" else None)
            T = T_world_wrist @ invert(ref.T_ik_wrist0) if ref.floating else np.eye(4)
            expected = pts @ T[:3, :3].T + T[:3, 3]
            errors.append(1e3 * np.linalg.norm(ref.keypoint_positions()[tips] - expected[tips], axis=1).max())
        errors = np.array(errors)
        out[wrist] = {"within_1mm": int((errors < 1.0).sum()), "poses": len(errors), "max_mm": float(errors.max())}
        print(f"  {mode:6s} reachable, {wrist} wrist: {out[wrist]['within_1mm']}/60 within 1 mm, "
              f"max {errors.max():.2f} mm", flush=True)
    return out


def evaluation(mode: str, demos: list[Path]) -> dict:
    spec = get_plugins().hands.get("leap")
    out = {}
    for retargeter in ("kinematic", "kinematic:contact"):
        evals = [evaluate_demo(d, spec, mode="free", retargeter=retargeter) for d in demos]
        row = aggregate(e.preference for e in evals).row()
        out[retargeter] = {"f1_pct": row["f1_pct"], "precision_pct": row["precision_pct"],
                           "recall_pct": row["recall_pct"], "completion": float(np.mean([e.completion for e in evals])),
                           "f1_pct_per_demo": [round(e.preference.row()["f1_pct"], 1) for e in evals],
                           "demos": [d.stem for d in demos]}
        print(f"  {mode:6s} eval {retargeter}: pooled F1 {row['f1_pct']:.1f} %, completion "
              f"{100 * out[retargeter]['completion']:.0f} %", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "cold_start.json")
    args = parser.parse_args()
    import os

    t0 = time.time()
    result = {"machine": {"cores": os.cpu_count(), "load_average_at_start": list(os.getloadavg())}, "modes": {}}
    solver.LevenbergMarquardt._search_cold_solve = _counted_search
    with tempfile.TemporaryDirectory() as tmp:
        demos = []
        for task in ("pick", "rotate", "wipe", "drawer"):
            for seed in (1, 2, 3):
                demos.append(Path(tmp) / f"{task}_{seed}.mcap")
                synthesize(task, seed=seed, path=demos[-1])
        for mode in MODES:
            _use(mode)
            result["modes"][mode] = {"human_inputs": human_inputs(mode), "reachable": reachable(mode),
                                     "evaluation": evaluation(mode, demos)}
    result["seconds"] = round(time.time() - t0, 1)
    write_json(args.out, result)
    print(f"wrote {args.out} ({result['seconds']} s)")


if __name__ == "__main__":
    main()

"""Synthesis rate of the simulated demonstrator, side by side with the raw MuJoCo step rate of the same scene.

Per task (its default object and style), over a few seeds:
- the synthesis rate: demonstration seconds produced per wall second by `synthesize` (attempts, physics, the
  scripted human, the three simulated devices, the tracker, writing the MCAP file) [s/s], median and p95;
- the attempts it took and the demonstration length [s];
- the peer: bare ``mj_step`` on the same compiled scene (task + hand, no control, no sensing) for the same
  simulated time, as a real-time factor [s/s]: the ceiling, and how much of the budget the rest takes.

    python benchmarks/bench_synth.py [--seeds 5] [--out benchmarks/results/synth.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from t2r_toolkit.synth.human import HumanHandParams, attach_human_hand
from t2r_toolkit.sim.scene import new_scene
from t2r_toolkit.synth import get_script, synthesize
from t2r_toolkit.synth.runner import SynthesisError
from t2r_toolkit.tasks import get_task

CASES = {"pick": ("cube", "pinch"), "drawer": ("bar", "pinch"), "rotate": ("cube", "pinch"), "wipe": ("eraser", "tripod")}


def stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, float)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "min": float(a.min()),
            "max": float(a.max()), "n": len(a)}


def raw_step_rate(task: str, obj: str, seed: int, seconds: float) -> float:
    """Simulated seconds per wall second of bare mj_step on the task scene with the hand attached."""
    scene = new_scene()
    inst = get_task(task).build(scene, object=obj, seed=seed)
    attach_human_hand(scene, HumanHandParams.from_seed(seed), pos=inst.hand_start_pos_world)
    model = scene.compile()
    data = mujoco.MjData(model)
    n = int(seconds / model.opt.timestep)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return n * model.opt.timestep / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "synth.json")
    args = ap.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for task, (obj, style) in CASES.items():
            assert style in get_script(task).styles
            rates, raw, durations, attempts, completions, failed = [], [], [], [], [], 0
            for seed in range(args.seeds):
                t0 = time.perf_counter()
                try:
                    r = synthesize(task, object=obj, style=style, seed=seed, path=Path(tmp) / f"{task}_{seed}.mcap")
                except SynthesisError:
                    failed += 1
                    continue
                wall = time.perf_counter() - t0
                rates.append(r.duration_s / wall)
                durations.append(r.duration_s)
                attempts.append(r.attempts)
                completions.append(r.completion)
                raw.append(raw_step_rate(task, obj, seed, r.duration_s))
            results[task] = {
                "object": obj, "style": style,
                "synthesis_rate_s_per_s": stats(rates),
                "raw_mj_step_rate_s_per_s": stats(raw),
                "demo_duration_s": stats(durations),
                "attempts": stats(attempts),
                "completion": stats(completions),
                "failed": failed,
            }
            s, p = results[task]["synthesis_rate_s_per_s"], results[task]["raw_mj_step_rate_s_per_s"]
            print(f"{task:7s} {obj}/{style}: synthesis {s['median']:5.1f} s/s (p95 {s['p95']:5.1f}), raw mj_step "
                  f"{p['median']:6.1f} s/s, {np.mean(attempts):.1f} attempts, {failed} failed")
    out = {"machine": {"python": platform.python_version(), "mujoco": mujoco.__version__,
                       "processor": platform.processor() or platform.machine()},
           "seeds": args.seeds, "tasks": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

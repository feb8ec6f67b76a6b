"""Contact reconstruction rate per hand (frames/s, one core) in tracked mode, beside the raw MuJoCo step rate.

One synthetic pick demonstration is retargeted once per hand; the benchmark then times `Reconstructor.run` over
it at the evaluation rate (30 Hz frames) for several physics steps, and `mj_step` alone on the same scene, in
the same run. The bound it shows: at 30 Hz frames and a 2 ms step a frame is 17 physics steps, so the frame rate
can never exceed raw_steps_per_s / 17.

    python benchmarks/bench_reconstruct.py [--repeats 5] [--out benchmarks/results/reconstruct.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from t2r_toolkit.demo.metadata import DemoMetadata
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.retarget.offline import retarget_keypoints
from t2r_toolkit.sim.objects import scene_builder
from t2r_toolkit.sim.reconstruct import Reconstructor
from t2r_toolkit.synth import synthesize

RATE_HZ = 30.0
TIMESTEPS = (0.002, 0.004, 0.008)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "reconstruct.json")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "pick.mcap"
        synthesize("pick", object="cube", style="pinch", seed=1, path=path)
        raw = read_demo(path)
    demo = raw.resample(RATE_HZ)
    valid = demo["/human/keypoints"].valid & demo["/human/wrist"].valid & demo["/object/pose"].valid
    poses = demo["/object/pose"].data[valid]
    results = {"benchmark": "reconstruct", "frame_rate_hz": RATE_HZ, "frames": int(valid.sum()),
               "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                           "load_avg": os.getloadavg()}, "hands": {}}
    goal = 2000.0
    for name in [n for n in ("leap_right", "allegro_right") if n in get_plugins().hands]:
        spec = get_plugins().hands.get(name)
        ref = retarget_keypoints(spec, demo["/human/keypoints"].data[valid], wrist=demo["/human/wrist"].data[valid],
                                 t=demo["/human/keypoints"].t[valid])
        t = ref.t - ref.t[0]
        rec = Reconstructor(spec, scene_builder(DemoMetadata.of(raw)), track_task=False)
        row = {}
        for ts in TIMESTEPS:
            rec.model.opt.timestep = ts
            runs, contacts = [], None
            for _ in range(args.repeats):
                start = time.perf_counter()
                out = rec.run(t, ref.q, ref.q_base, poses)
                runs.append(len(t) / (time.perf_counter() - start))
                contacts = out.contact
            substeps = round(1 / RATE_HZ / ts)
            data = mujoco.MjData(rec.model)
            rec.reset(ref.q[0], ref.q_base[0], poses[0])
            data = rec.data
            n = 3000
            start = time.perf_counter()
            for _ in range(n):
                mujoco.mj_step(rec.model, data)
            raw_steps = n / (time.perf_counter() - start)
            row[f"{ts * 1000:g}ms"] = {
                "substeps_per_frame": substeps, "frames_per_s_median": float(np.median(runs)),
                "frames_per_s_p5": float(np.percentile(runs, 5)), "raw_steps_per_s": raw_steps,
                "bound_frames_per_s": raw_steps / substeps, "contact_frames_per_region": contacts.sum(0).tolist()}
        rec.model.opt.timestep = TIMESTEPS[0]
        results["hands"][name] = row
        print(f"{name}:")
        for key, r in row.items():
            print(f"  step {key:>5}: {r['frames_per_s_median']:7.0f} frames/s (p5 {r['frames_per_s_p5']:.0f}); "
                  f"raw mj_step {r['raw_steps_per_s']:.0f}/s -> bound {r['bound_frames_per_s']:.0f} frames/s at "
                  f"{r['substeps_per_frame']} substeps; goal {goal:.0f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

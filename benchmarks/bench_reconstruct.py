"""Contact reconstruction rate per hand (frames/s, one core) in tracked mode, beside the raw MuJoCo step rate.

One synthetic pick demonstration is retargeted once per hand; the benchmark then times `Reconstructor.run` over
it at the evaluation rate (30 Hz frames) for several physics steps, and `mj_step` alone on the same scene, in
the same run. The bound it shows: at 30 Hz frames and a 2 ms step a frame is 17 physics steps, so the frame rate
can never exceed raw_steps_per_s / 17 (raw: the scene stepped from the first frame's state, the hand not touching
anything, so cheaper steps than the run's); and the share of a run's own time outside ``mj_step`` (each call
timed).

With ``--collision model capsules`` (the default) each hand runs twice, with its model file's collision geoms
(``hands``) and with fitted capsules (``hands_capsules``, `t2r_toolkit.hands.primitives`), in the same run.

    python benchmarks/bench_reconstruct.py [--repeats 5] [--collision model capsules]
        [--out benchmarks/results/reconstruct.json]

``--batch 1,2,4,8 --threads 1,2``: many demonstrations at once instead (`t2r_toolkit.sim.batch`): K synthetic
pick demonstrations (seeds 1..K, LEAP, 2 ms, tracked) reconstructed one after another by `Reconstructor` and
together by `BatchReconstructor` on each thread count, side by side in one run: frames/s by wall time (median, p5
over the repeats: the p95 of the run time) and by the process's CPU time (per core), per-frame ms (median, p95);
then ``t2r eval`` of ``--eval-demos`` of them, ``--batch 1`` against ``--batch K --threads N``. Writes
benchmarks/results/reconstruct_batch.json (``--out`` to change).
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
from t2r_toolkit.hands.spec import COLLISION_GEOMS, with_collision
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.retarget.offline import retarget_keypoints
from t2r_toolkit.sim.objects import scene_builder
from t2r_toolkit.sim.reconstruct import Reconstructor
from t2r_toolkit.synth import synthesize

RATE_HZ = 30.0
TIMESTEPS = (0.002, 0.004, 0.008)


def in_step_share(rec: Reconstructor, t: np.ndarray, ref, poses: np.ndarray) -> float:
    """Share of one `Reconstructor.run`'s CPU time (this thread's: a loaded machine's descheduling is not counted)
    spent inside ``mj_step``, timed call by call; the timer's own cost, measured on an empty call, is taken off the
    run's total. The rest is Python around the physics, and ``mj_fwdPosition``/``mj_sensorPos`` once a frame for
    the held object's sensors."""
    real, inside, calls, clock = mujoco.mj_step, [0.0], [0], time.thread_time

    def timed(model, data):
        start = clock()
        real(model, data)
        inside[0] += clock() - start
        calls[0] += 1

    def empty(model, data):
        start = clock()
        inside[0] += clock() - start
        calls[0] += 1

    n = 5000
    start = clock()
    for _ in range(n):
        empty(None, None)
    per_call = (clock() - start) / n
    inside[0], calls[0] = 0.0, 0
    mujoco.mj_step = timed
    try:
        start = clock()
        rec.run(t, ref.q, ref.q_base, poses)
        total = clock() - start
    finally:
        mujoco.mj_step = real
    return inside[0] / max(total - calls[0] * per_call, inside[0])


def _counts(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated integers") from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected integers >= 0")
    return values


def _rates(frames: int, walls: list[float], cpus: list[float], ms: np.ndarray) -> dict:
    fps = frames / np.asarray(walls)
    return {"frames": frames, "frames_per_s_median": float(np.median(fps)), "frames_per_s_p5": float(np.percentile(fps, 5)),
            "frames_per_cpu_s_median": float(np.median(frames / np.asarray(cpus))),
            "frame_ms_median": float(np.median(ms)), "frame_ms_p95": float(np.percentile(ms, 95))}


def batch_main(args) -> None:
    """The ``--batch`` mode (see the module docstring)."""
    import contextlib
    import io

    from t2r_toolkit.cli import main as t2r
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter
    from t2r_toolkit.sim.batch import BatchReconstructor

    spec = get_plugins().hands.get("leap")
    n_demos = max(max(args.batch), args.eval_demos)
    results = {"benchmark": "reconstruct_batch", "hand": spec.name, "timestep_ms": 2, "mode": "tracked",
               "repeats": args.repeats, "machine": {"cpu": platform.processor() or platform.machine(),
                                                    "cores": os.cpu_count(), "load_avg_start": os.getloadavg()},
               "batch": {}, "eval": {}}
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for seed in range(1, n_demos + 1):
            paths.append(Path(tmp) / f"pick_{seed}.mcap")
            synthesize("pick", object="cube", style="pinch", seed=seed, path=paths[-1])
        worlds = []
        for path in paths[:max(args.batch)]:
            demo = prepare(path, RATE_HZ, touch=False)
            ref = run_retargeter(build_retargeter("kinematic", spec), demo)
            worlds.append((scene_builder(DemoMetadata.of(demo.raw)), demo.t - demo.t[0], ref.q, ref.q_base,
                           demo.object_pose))
        for K in args.batch:
            chosen = worlds[:K]
            frames = sum(len(w[1]) for w in chosen)
            serial = [Reconstructor(spec, w[0], track_task=False) for w in chosen]
            batches = {n: BatchReconstructor.of(spec, [w[0] for w in chosen], track_task=False, threads=n)
                       for n in args.threads}
            walls = {"serial": [], **{n: [] for n in args.threads}}
            cpus = {key: [] for key in walls}
            ms = {key: [] for key in walls}
            for _ in range(args.repeats):  # interleaved, so that the load falls on every variant alike
                start, start_cpu = time.perf_counter(), time.process_time()
                outs = [rec.run(*w[1:]) for rec, w in zip(serial, chosen)]
                walls["serial"].append(time.perf_counter() - start)
                cpus["serial"].append(time.process_time() - start_cpu)
                ms["serial"].extend(np.concatenate([o.compute_ms for o in outs]))
                for n, batch in batches.items():
                    start, start_cpu = time.perf_counter(), time.process_time()
                    outs = batch.run(*[[w[k] for w in chosen] for k in range(1, 5)])
                    walls[n].append(time.perf_counter() - start)
                    cpus[n].append(time.process_time() - start_cpu)
                    # the frame's wall time (each world's compute_ms is it over the K worlds)
                    ms[n].extend(outs[0].compute_ms * K)
            row = {"serial": _rates(frames, walls["serial"], cpus["serial"], np.asarray(ms["serial"]))}
            for n in args.threads:
                row[f"threads_{n}"] = _rates(frames, walls[n], cpus[n], np.asarray(ms[n]))
            results["batch"][str(K)] = row
            line = "  ".join(f"{key} {r['frames_per_s_median']:6.0f} (p5 {r['frames_per_s_p5']:.0f}, "
                             f"{r['frames_per_cpu_s_median']:.0f}/cpu-s)" for key, r in row.items())
            print(f"K={K:2d} frames/s: {line}")
        demos = [str(p) for p in paths[:args.eval_demos]]
        runs = [("serial", ["--batch", "1"])] + [(f"batch_{args.eval_demos}_threads_{n}",
                                                 ["--batch", str(args.eval_demos), "--threads", str(n)])
                                                for n in args.threads]
        walls = {name: [] for name, _ in runs}
        rows = {}
        for _ in range(args.eval_repeats):
            for name, extra in runs:
                start = time.perf_counter()
                with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.redirect_stderr(io.StringIO()):
                    code = t2r(["eval", *demos, "--json", *extra])
                walls[name].append(time.perf_counter() - start)
                if code != 0:
                    raise SystemExit(f"t2r eval {' '.join(extra)} failed ({code})")
                rows[name] = [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in json.loads(out.getvalue())]
        same = all(r == rows["serial"] for r in rows.values())
        results["eval"] = {"demos": args.eval_demos, "retargeter": "default", "same_metrics": same,
                           **{name: {"wall_s_median": float(np.median(w)), "wall_s_all": w} for name, w in walls.items()}}
        print(f"t2r eval of {args.eval_demos} demos: " + ", ".join(
            f"{name} {np.median(w):.2f} s" for name, w in walls.items()) + f"; same metrics: {same}")
    results["machine"]["load_avg_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None, help="default: benchmarks/results/reconstruct.json "
                                                               "(--batch: reconstruct_batch.json)")
    parser.add_argument("--batch", type=_counts, default=None, help="K demonstrations at once, e.g. 1,2,4,8")
    parser.add_argument("--threads", type=_counts, default=[1, 2], help="with --batch: thread counts (0: every core)")
    parser.add_argument("--eval-demos", type=int, default=8, help="with --batch: demonstrations for the t2r eval timing")
    parser.add_argument("--eval-repeats", type=int, default=2)
    parser.add_argument("--collision", nargs="+", choices=COLLISION_GEOMS, default=list(COLLISION_GEOMS))
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if args.batch is not None:
        if min(args.batch) < 1:
            parser.error("--batch: expected counts >= 1")
        args.out = args.out or Path(__file__).parent / "results" / "reconstruct_batch.json"
        batch_main(args)
        return
    args.out = args.out or Path(__file__).parent / "results" / "reconstruct.json"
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
    for name, geoms in [(n, g) for n in ("leap_right", "allegro_right") if n in get_plugins().hands
                        for g in args.collision]:
        spec = with_collision(get_plugins().hands.get(name), geoms)
        ref = retarget_keypoints(spec, demo["/human/keypoints"].data[valid], wrist=demo["/human/wrist"].data[valid],
                                 t=demo["/human/keypoints"].t[valid])
        t = ref.t - ref.t[0]
        rec = Reconstructor(spec, scene_builder(DemoMetadata.of(raw)), track_task=False)
        row = {}
        for ts in TIMESTEPS:
            rec.model.opt.timestep = ts
            runs, cpu, contacts, frame_ms = [], [], None, []
            for _ in range(args.repeats):
                start, start_cpu = time.perf_counter(), time.thread_time()
                out = rec.run(t, ref.q, ref.q_base, poses)
                runs.append(len(t) / (time.perf_counter() - start))
                cpu.append(len(t) / (time.thread_time() - start_cpu))
                contacts = out.contact
                frame_ms += out.compute_ms.tolist()
            share = min(in_step_share(rec, t, ref, poses) for _ in range(3))
            substeps = round(1 / RATE_HZ / ts)
            data = mujoco.MjData(rec.model)
            rec.reset(ref.q[0], ref.q_base[0], poses[0])
            data = rec.data
            n = 3000
            start, start_cpu = time.perf_counter(), time.thread_time()
            for _ in range(n):
                mujoco.mj_step(rec.model, data)
            raw_steps = n / (time.perf_counter() - start)
            raw_cpu = n / (time.thread_time() - start_cpu)
            row[f"{ts * 1000:g}ms"] = {
                "substeps_per_frame": substeps, "frames_per_s_median": float(np.median(runs)),
                "frames_per_s_p5": float(np.percentile(runs, 5)), "raw_steps_per_s": raw_steps,
                "frame_ms_median": float(np.median(frame_ms)), "frame_ms_p95": float(np.percentile(frame_ms, 95)),
                "cpu_frames_per_s_median": float(np.median(cpu)), "cpu_raw_steps_per_s": raw_cpu,
                "in_run_step_share": share, "outside_step_share": 1.0 - share,
                "bound_frames_per_s": raw_steps / substeps, "contact_frames_per_region": contacts.sum(0).tolist()}
        rec.model.opt.timestep = TIMESTEPS[0]
        results.setdefault("hands" if geoms == "model" else f"hands_{geoms}", {})[name] = row
        print(f"{name} ({geoms} collision geoms):")
        for key, r in row.items():
            print(f"  step {key:>5}: {r['frames_per_s_median']:7.0f} frames/s (p5 {r['frames_per_s_p5']:.0f}; "
                  f"{r['cpu_frames_per_s_median']:.0f} by CPU time, raw {r['cpu_raw_steps_per_s']:.0f} steps/s); "
                  f"raw mj_step {r['raw_steps_per_s']:.0f}/s -> bound {r['bound_frames_per_s']:.0f} frames/s at "
                  f"{r['substeps_per_frame']} substeps; frame p95 {r['frame_ms_p95']:.2f} ms; in the run "
                  f"{100 * r['outside_step_share']:.0f} % of the "
                  f"time outside mj_step; goal {goal:.0f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

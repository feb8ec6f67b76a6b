"""Collision primitives against the model's own geoms: the same demonstrations evaluated with each, side by side.

Per hand, `t2r eval --retargeter kinematic:contact --mode free` (`evaluate_demo`) on synthetic demonstrations of
the four tasks (pick, rotate, wipe, drawer; seeds 1..N, each task's default object and style), once with
``collision.geoms = "model"`` (the hand file's geoms) and once with ``"capsules"`` (`t2r_toolkit.hands.primitives`):
F1, precision, recall (pooled over a task's seeds, the paper's aggregate), completion and object error (means),
and the F1 difference capsules - model per seed with its mean and spread; next to it the spread of the model's
own F1 over the seeds (what "within the seed spread" is measured against).

Then where ``mj_step``'s time goes in the reconstruction of one pick with each set: MuJoCo's per-stage timers
(`mujoco.mjtTimer`, read from a native clock, libgomp's ``omp_get_wtime`` through ctypes, so that timing costs no
Python call; skipped without libgomp) and the contacts per step by geom-type pair; what one pair in contact costs
``mj_collision`` for each type pair; and the CPU-time frame rates of a tracked pick with the two sets' runs
alternating (``--speed-only``: the last two alone, added to the JSON).

    python benchmarks/bench_collision.py [--seeds 3] [--hands leap_right allegro_right] [--speed-only] \
        [--out benchmarks/results/collision.json]
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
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
from t2r_toolkit.eval.evaluate import evaluate_demo
from t2r_toolkit.eval.metrics import aggregate
from t2r_toolkit.hands.model import build_hand
from t2r_toolkit.hands.spec import with_collision
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.retarget.offline import retarget_keypoints
from t2r_toolkit.sim.objects import scene_builder
from t2r_toolkit.sim.reconstruct import Reconstructor
from t2r_toolkit.synth import synthesize

TASKS = ("pick", "rotate", "wipe", "drawer")
SETS = ("model", "capsules")
STAGES = ("STEP", "FORWARD", "POSITION", "VELOCITY", "ACTUATION", "CONSTRAINT", "ADVANCE", "POS_KINEMATICS",
          "POS_INERTIA", "POS_COLLISION", "COL_BROAD", "COL_NARROW", "POS_MAKE", "POS_PROJECT")


def score(evals) -> dict:
    """Pooled F1/precision/recall, mean completion and object error of ``evals`` (one per seed), and per seed."""
    row = aggregate(e.preference for e in evals).row()
    obj = [e.object_error["position_pct"] for e in evals if e.object_error is not None]
    return {"f1_pct": row["f1_pct"], "precision_pct": row["precision_pct"], "recall_pct": row["recall_pct"],
            "completion": float(np.mean([e.completion or 0.0 for e in evals])),
            "object_error_pct": float(np.mean(obj)) if obj else None,
            "reconstruct_ms_median": float(np.median([e.reconstruct_ms for e in evals])),
            "retarget_ms_median": float(np.median([e.retarget_ms for e in evals])),
            "f1_pct_per_seed": [e.preference.row()["f1_pct"] for e in evals],
            "completion_per_seed": [e.completion for e in evals]}


def difference(model: dict, capsules: dict) -> dict:
    """The F1 difference capsules - model per seed (nan-free seeds only), its mean and spread, and the spread of
    the model's own F1 over the seeds."""
    a, b = np.array(model["f1_pct_per_seed"], float), np.array(capsules["f1_pct_per_seed"], float)
    ok = np.isfinite(a) & np.isfinite(b)
    d = b[ok] - a[ok]
    return {"f1_pooled_diff_pct": capsules["f1_pct"] - model["f1_pct"],
            "f1_diff_per_seed": d.round(2).tolist(), "f1_diff_mean": float(d.mean()) if len(d) else None,
            "f1_diff_std": float(d.std(ddof=1)) if len(d) > 1 else None,
            "model_f1_seed_std": float(a[ok].std(ddof=1)) if ok.sum() > 1 else None,
            "completion_diff": capsules["completion"] - model["completion"]}


def native_clock():
    """A ctypes clock MuJoCo's timers call without Python (libgomp's omp_get_wtime [s]), or None."""
    name = ctypes.util.find_library("gomp")
    if name is None:
        return None
    lib = ctypes.CDLL(name)
    return ctypes.CFUNCTYPE(ctypes.c_double)(("omp_get_wtime", lib))


def step_profile(spec, demo_path: Path, mode: str = "tracked") -> dict:
    """Per-stage time of ``mj_step`` [us per step] and contacts per step in one reconstruction of ``demo_path``."""
    raw = read_demo(demo_path)
    demo = raw.resample(30.0)
    valid = demo["/human/keypoints"].valid & demo["/human/wrist"].valid & demo["/object/pose"].valid
    poses = demo["/object/pose"].data[valid]
    ref = retarget_keypoints(spec, demo["/human/keypoints"].data[valid], wrist=demo["/human/wrist"].data[valid],
                             t=demo["/human/keypoints"].t[valid])
    t = ref.t - ref.t[0]
    rec = Reconstructor(spec, scene_builder(DemoMetadata.of(raw)), track_task=False, mode=mode)
    model = rec.model
    ncon, nefc, pairs = [], [], {}
    real = mujoco.mj_step

    def counting(m, d):
        real(m, d)
        ncon.append(d.ncon)
        nefc.append(d.nefc)
        for c in range(d.ncon):
            g = d.contact.geom[c]
            key = "-".join(sorted(mujoco.mjtGeom(int(m.geom_type[x])).name[7:].lower() for x in g))
            pairs[key] = pairs.get(key, 0) + 1

    mujoco.mj_step = counting
    try:
        rec.run(t, ref.q, ref.q_base, None if mode == "free" else poses)
    finally:
        mujoco.mj_step = real
    out = {"mode": mode, "geom_types": {mujoco.mjtGeom(k).name[7:].lower(): int(n) for k, n in
                                        enumerate(np.bincount(model.geom_type)) if n},
           "contacts_per_step_mean": float(np.mean(ncon)), "contacts_per_step_p95": float(np.percentile(ncon, 95)),
           "constraint_rows_per_step_mean": float(np.mean(nefc)),
           "contacts_per_step_by_pair": {k: v / len(ncon) for k, v in sorted(pairs.items(), key=lambda x: -x[1])}}
    clock = native_clock()
    if clock is None:
        return out
    mujoco.set_mjcb_time(clock)
    try:
        best = None
        for _ in range(3):  # the fastest of three: least disturbed by the machine's load
            rec.run(t, ref.q, ref.q_base, None if mode == "free" else poses)  # reset() clears the timers
            timer = rec.data.timer
            steps = timer[mujoco.mjtTimer.mjTIMER_STEP].number
            us = {s: 1e6 * timer[getattr(mujoco.mjtTimer, f"mjTIMER_{s}")].duration / steps for s in STAGES}
            if best is None or us["STEP"] < best["STEP"]:
                best = us
    finally:
        mujoco.set_mjcb_time(None)
    out["us_per_step"] = best
    out["share_of_step"] = {k: v / best["STEP"] for k, v in best.items()}
    return out


PAIRS = {  # two free bodies, the second resting 1 mm into the first's top face (a pair in contact)
    "box-box": ("box", "0.02 0.02 0.02", "box", "0.01 0.007 0.002", 0.021),
    "box-capsule": ("box", "0.02 0.02 0.02", "capsule", "0.0046 0.005", 0.0236),
    "box-sphere": ("box", "0.02 0.02 0.02", "sphere", "0.005", 0.024),
    "capsule-capsule": ("capsule", "0.0046 0.005", "capsule", "0.0046 0.005", 0.0082),
}


def pair_costs(n: int = 50000) -> dict:
    """[us] ``mj_collision`` of one geom pair in contact, for each type pair of `PAIRS`: the call with the pair's
    collision on minus the call with it off (the broadphase's own cost), the best of three."""
    out = {}
    for name, (t1, s1, t2, s2, z) in PAIRS.items():
        xml = (f'<mujoco><worldbody><body><freejoint/><geom type="{t1}" size="{s1}"/></body><body pos="0 0 {z}">'
               f'<freejoint/><geom type="{t2}" size="{s2}" euler="90 0 0"/></body></worldbody></mujoco>')
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)

        def per_call(model=model, data=data) -> float:
            best = np.inf
            for _ in range(3):
                start = time.perf_counter()
                for _ in range(n):
                    mujoco.mj_collision(model, data)
                best = min(best, (time.perf_counter() - start) / n)
            return 1e6 * best

        on = per_call()
        contacts = int(data.ncon)
        model.geom_contype[:] = 0
        off = per_call()
        out[name] = {"us_per_pair": on - off, "contacts": contacts}
    return out


def interleaved_rates(specs: dict, demo_path: Path, repeats: int = 10) -> dict:
    """CPU-time frames/s of tracked reconstruction of ``demo_path`` with each collision set (``specs``: set ->
    HandSpec), the sets' runs alternating (so that the machine's load falls on both alike), and the ratio."""
    raw = read_demo(demo_path)
    demo = raw.resample(30.0)
    valid = demo["/human/keypoints"].valid & demo["/human/wrist"].valid & demo["/object/pose"].valid
    poses = demo["/object/pose"].data[valid]
    first = next(iter(specs.values()))
    ref = retarget_keypoints(first, demo["/human/keypoints"].data[valid], wrist=demo["/human/wrist"].data[valid],
                             t=demo["/human/keypoints"].t[valid])  # the same targets for both
    t = ref.t - ref.t[0]
    recs = {s: Reconstructor(spec, scene_builder(DemoMetadata.of(raw)), track_task=False) for s, spec in specs.items()}
    cpu = {s: [] for s in recs}
    for _ in range(repeats):
        for s, rec in recs.items():
            start = time.thread_time()
            rec.run(t, ref.q, ref.q_base, poses)
            cpu[s].append(len(t) / (time.thread_time() - start))
    out = {s: {"cpu_frames_per_s_median": float(np.median(v)), "cpu_frames_per_s_p5": float(np.percentile(v, 5))}
           for s, v in cpu.items()}
    out["ratio_capsules_to_model"] = out["capsules"]["cpu_frames_per_s_median"] / out["model"]["cpu_frames_per_s_median"]
    return out


def narrow_phase_pairs(spec, demo_path: Path) -> dict:
    """Geom pairs per physics step that pass the broad phase (their bounding boxes overlap) and reach MuJoCo's
    narrow phase, by geom-type pair, in the tracked reconstruction of ``demo_path``; counted by a contact filter
    (`mujoco.set_mjcb_contactfilter`) that applies the default contype/conaffinity rule, so physics is unchanged.
    ``bounding-spheres-apart``: pairs the narrow phase's first test (bounding spheres) turns away at once."""
    raw = read_demo(demo_path)
    demo = raw.resample(30.0)
    valid = demo["/human/keypoints"].valid & demo["/human/wrist"].valid & demo["/object/pose"].valid
    ref = retarget_keypoints(spec, demo["/human/keypoints"].data[valid], wrist=demo["/human/wrist"].data[valid],
                             t=demo["/human/keypoints"].t[valid])
    rec = Reconstructor(spec, scene_builder(DemoMetadata.of(raw)), track_task=False)
    m = rec.model
    counts, steps = {}, [0]

    def contact_filter(model, data, g1, g2) -> int:
        if not (m.geom_contype[g1] & m.geom_conaffinity[g2] or m.geom_contype[g2] & m.geom_conaffinity[g1]):
            return 1  # the default rule: no contact
        reach = m.geom_rbound[g1] + m.geom_rbound[g2] + max(m.geom_margin[g1], m.geom_margin[g2])
        if np.linalg.norm(data.geom_xpos[g1] - data.geom_xpos[g2]) > reach:
            key = "bounding-spheres-apart"
        else:
            key = "-".join(sorted(mujoco.mjtGeom(int(m.geom_type[g])).name[7:].lower() for g in (g1, g2)))
        counts[key] = counts.get(key, 0) + 1
        return 0

    real = mujoco.mj_step

    def counting(model, data):
        real(model, data)
        steps[0] += 1

    mujoco.set_mjcb_contactfilter(contact_filter)
    mujoco.mj_step = counting
    try:
        rec.run(ref.t - ref.t[0], ref.q, ref.q_base, demo["/object/pose"].data[valid])
    finally:
        mujoco.mj_step = real
        mujoco.set_mjcb_contactfilter(None)
    return {k: v / steps[0] for k, v in sorted(counts.items(), key=lambda x: -x[1])}


def speed(results: dict, hands: list[str], demo_path: Path | None = None) -> None:
    """The speed sections into ``results``: per-pair collider costs, and per hand the interleaved frame rates of a
    pick (synthesized here when ``demo_path`` is None)."""
    results["pair_costs"] = pair_costs()
    results["speed_load_avg"] = os.getloadavg()
    for name, row in results["pair_costs"].items():
        print(f"{name}: {row['us_per_pair']:.2f} us a pair in contact, {row['contacts']} contact(s)")
    with tempfile.TemporaryDirectory() as tmp:
        if demo_path is None:
            demo_path = Path(tmp) / "pick_1.mcap"
            synthesize("pick", seed=1, path=demo_path)
        for name in hands:
            base = get_plugins().hands.get(name)
            rates = interleaved_rates({s: with_collision(base, s) for s in SETS}, demo_path)
            results["hands"].setdefault(name, {})["interleaved"] = rates
            pairs = {s: narrow_phase_pairs(with_collision(base, s), demo_path) for s in SETS}
            results["hands"][name]["narrow_phase_pairs_per_step"] = pairs
            print(f"{name}: narrow-phase pairs a step {pairs}")
            print(f"{name}: CPU frames/s model {rates['model']['cpu_frames_per_s_median']:.0f}, capsules "
                  f"{rates['capsules']['cpu_frames_per_s_median']:.0f} ({rates['ratio_capsules_to_model']:.2f}x)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3, help="demonstrations per task: seeds 1..N")
    parser.add_argument("--hands", nargs="+", default=["leap_right"])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "collision.json")
    parser.add_argument("--speed-only", action="store_true", help="only the speed sections (the per-pair collider "
                        "costs, the interleaved frame rates), written into the --out file beside its other results")
    args = parser.parse_args()
    if args.speed_only:
        results = json.loads(args.out.read_text()) if args.out.is_file() else {"benchmark": "collision", "hands": {}}
        speed(results, args.hands)
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.out}")
        return
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    results = {"benchmark": "collision", "retargeter": "kinematic:contact", "mode": "free",
               "seeds": list(range(1, args.seeds + 1)),
               "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                           "load_avg": os.getloadavg()}, "hands": {}}
    with tempfile.TemporaryDirectory() as tmp:
        demos = {}
        for task in args.tasks:
            for seed in results["seeds"]:
                path = Path(tmp) / f"{task}_{seed}.mcap"
                synthesize(task, seed=seed, path=path)
                demos[task, seed] = path
        for name in args.hands:
            base = get_plugins().hands.get(name)
            specs = {s: with_collision(base, s) for s in SETS}
            fits = build_hand(specs["capsules"]).report.collision_fits
            hand = {"tolerance_m": base.collision.tolerance,
                    "fits": {f.name: {"original": f.original, "primitive": f.primitive,
                                      "deviation_mm": round(1e3 * f.deviation_m, 2)} for f in fits},
                    "tasks": {}, "pooled": {}, "profile": {}}
            evals = {s: [] for s in SETS}
            for task in args.tasks:
                row = {}
                for s in SETS:
                    start = time.perf_counter()
                    es = [evaluate_demo(demos[task, seed], specs[s], mode="free", retargeter="kinematic:contact")
                          for seed in results["seeds"]]
                    evals[s] += es
                    row[s] = score(es) | {"wall_s": time.perf_counter() - start}
                row["difference"] = difference(row["model"], row["capsules"])
                hand["tasks"][task] = row
                print(f"{name} {task}: F1 model {row['model']['f1_pct']:.1f} capsules {row['capsules']['f1_pct']:.1f}"
                      f" (per seed {row['model']['f1_pct_per_seed']} / {row['capsules']['f1_pct_per_seed']}); "
                      f"completion {row['model']['completion']:.2f} / {row['capsules']['completion']:.2f}", flush=True)
            hand["pooled"] = {s: score(evals[s]) for s in SETS}
            hand["pooled"]["difference"] = difference(hand["pooled"]["model"], hand["pooled"]["capsules"])
            for s in SETS:
                hand["profile"][s] = {mode: step_profile(specs[s], demos["pick", 1], mode) for mode in ("tracked", "free")}
            results["hands"][name] = hand
            p, d = hand["pooled"], hand["pooled"]["difference"]
            print(f"{name} pooled: F1 model {p['model']['f1_pct']:.1f} capsules {p['capsules']['f1_pct']:.1f} "
                  f"(diff per demo mean {d['f1_diff_mean']}, sd {d['f1_diff_std']}; model F1 sd over demos "
                  f"{d['model_f1_seed_std']})", flush=True)
        speed(results, args.hands, demos["pick", 1])
    results["note"] = ("2 shared cores, under load (timings: compare the two sets within this run); F1, precision, "
                       "recall pooled over a task's seeds; completion and object error their means")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

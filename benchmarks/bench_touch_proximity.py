"""How often the synthetic human's touch disagrees with the object-aware reference's proximity rule, with the human
touch model (the glove's flaws and the person's ways of touching) on and off.

    python benchmarks/bench_touch_proximity.py [--seeds 1 2 3] [--out benchmarks/results/synth_touch.json]
    python benchmarks/bench_touch_proximity.py --keep [--keep-seeds 0 1 2 3 4]   # + kept / first attempt per style

Per demonstration (`t2r demo synth` of pick/cube/pinch, rotate/cube/pinch, wipe/eraser/tripod, drawer/bar/pinch,
the same seeds with the model on and off, so the scene and the person are the same):

- the human touch c_H: the glove binarised as every stage reads it (`prepare` at 30 Hz, thresholds calibrated on
  the rest);
- the proximity rule of the object-aware reference (``kinematic:contact``): fingertip region T_k is predicted in
  contact when the human's own tip keypoint (world frame, from the recorded wrist pose) lies within
  ``contact_close_m`` (15 mm) of the object's surface (at the tracked pose), the distance at which the reference
  puts that robot fingertip fully onto the object; the palm regions never (the reference keeps the palm off);
- per region: the share of frames where the two disagree, split into touch without proximity and proximity
  without touch; and ``t2r eval --retargeter kinematic:contact``'s F1 against c_H (tracked mode): what a teacher
  without the tactile reward starts from.

``--keep`` also synthesizes every scripted task/object/style over ``--keep-seeds`` with the defaults (model on) and
records kept, first-attempt and the human contact fractions (docs/synthetic-demonstrator.md's tables).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from t2r_toolkit.jsonio import dumps

CASES = (("pick", "cube", "pinch"), ("rotate", "cube", "pinch"), ("wipe", "eraser", "tripod"),
         ("drawer", "bar", "pinch"))
STYLES = (("pick", "cube", "pinch"), ("pick", "cube", "tripod"), ("pick", "cylinder", "pinch"),
          ("pick", "cylinder", "power"), ("pick", "sphere", "tripod"), ("pick", "mug", "pinch"),
          ("drawer", "bar", "pinch"), ("drawer", "knob", "pinch"), ("rotate", "cube", "pinch"),
          ("rotate", "cube", "tripod"), ("wipe", "eraser", "tripod"), ("wipe", "eraser", "pinch"))
TIPS = (4, 8, 12, 16, 20)
"""Keypoint indices of the five fingertips, thumb..little (T1..T5)."""
REGIONS = ("T1", "T2", "T3", "T4", "T5", "P1", "P2", "P3", "P4")


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """(T, 4) wxyz -> (T, 3, 3)."""
    w, x, y, z = np.moveaxis(np.asarray(q, float) / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def tip_distances(demo) -> np.ndarray:
    """(T, 5) [m] signed distance of each human fingertip keypoint to the object's surface (0.1 when farther)."""
    from t2r_toolkit.reference.surface import ObjectSurface
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

    surface = ObjectSurface(task_object_geometry(scene_builder(demo.meta), demo.meta.object or "object").mjspec())
    Rw, tw = quat_matrix(demo.wrist[:, 3:]), demo.wrist[:, :3]
    Ro, to = quat_matrix(demo.object_pose[:, 3:]), demo.object_pose[:, :3]
    world = np.einsum("tij,tkj->tki", Rw, demo.keypoints[:, TIPS]) + tw[:, None]
    local = np.einsum("tji,tkj->tki", Ro, world - to[:, None])
    out = np.full((demo.frames, len(TIPS)), 0.1)
    for t in range(demo.frames):
        for k in range(len(TIPS)):
            hit = surface.nearest(local[t, k], max_distance=0.1)
            if hit is not None:
                out[t, k] = hit[1]
    return out


def proximity_rule(distance: np.ndarray) -> np.ndarray:
    """(T, 9) bool: T1..T5 where the tip is within the reference's full-contact distance, the palm never."""
    from t2r_toolkit.reference.options import OBJECT_AWARE

    out = np.zeros((len(distance), len(REGIONS)), bool)
    out[:, :5] = distance <= OBJECT_AWARE.contact_close_m
    return out


def measure(path: Path, spec) -> dict:
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.eval.evaluate import evaluate_demo

    demo = prepare(path, 30.0)
    human = np.asarray(demo.human_touch, bool)
    pred = proximity_rule(tip_distances(demo))
    ev = evaluate_demo(path, spec, retargeter="kinematic:contact")
    return {"frames": demo.frames, "human": human.sum(0).tolist(), "proximity": pred.sum(0).tolist(),
            "touch_only": (human & ~pred).sum(0).tolist(), "proximity_only": (pred & ~human).sum(0).tolist(),
            "f1_kinematic_contact_pct": ev.preference.row()["f1_pct"],
            "behaviour": demo.raw.metadata.get("human_touch", {}).get("behaviour")}


def pooled(rows: list[dict]) -> dict:
    frames = sum(r["frames"] for r in rows)
    out = {"frames": frames, "regions": {}}
    for k, name in enumerate(REGIONS):
        t_only = sum(r["touch_only"][k] for r in rows)
        p_only = sum(r["proximity_only"][k] for r in rows)
        out["regions"][name] = {"disagree_pct": 100 * (t_only + p_only) / frames,
                                "touch_only_pct": 100 * t_only / frames, "proximity_only_pct": 100 * p_only / frames,
                                "human_pct": 100 * sum(r["human"][k] for r in rows) / frames}
    dis = [out["regions"][n]["disagree_pct"] for n in REGIONS]
    out["disagree_pct_mean"] = float(np.mean(dis))
    out["f1_kinematic_contact_pct"] = [r["f1_kinematic_contact_pct"] for r in rows]
    return out


def keep_table(seeds, tmp: Path) -> dict:
    from t2r_toolkit.demo.reader import read_demo
    from t2r_toolkit.sensors.touch import human_touch
    from t2r_toolkit.synth import synthesize

    out = {}
    for task, obj, style in STYLES:
        rows = []
        for seed in seeds:
            r = synthesize(task, object=obj, style=style, seed=seed, path=tmp / f"keep_{task}_{obj}_{style}_{seed}.mcap",
                           raise_on_failure=False)
            row = {"seed": seed, "kept": r.kept, "attempts": r.attempts, "completion": r.completion,
                   "assisted": r.assistance.get("fraction_assisted", 0.0)}
            if r.kept:
                touch = human_touch(read_demo(r.path))
                row["contact"] = dict(zip(touch.layout.region_names, touch.contact.mean(0).round(3).tolist()))
                behaviour = r.metadata["human_touch"]["behaviour"] or {}
                row["palm_rest"] = (behaviour.get("palm") or {}).get("touched")
            rows.append(row)
            print(task, obj, style, seed, row["kept"], row["attempts"], flush=True)
        out[f"{task}/{obj}/{style}"] = rows
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--keep", action="store_true")
    ap.add_argument("--keep-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "synth_touch.json")
    args = ap.parse_args()
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.synth import SynthConfig, synthesize

    spec = get_plugins().hands.get("leap")
    results = {"benchmark": "touch_proximity", "seeds": args.seeds, "cpu_count": os.cpu_count(),
               "rule": "T_k predicted where the human tip keypoint is within OBJECT_AWARE.contact_close_m of the "
                       "object's surface; palm regions never", "cases": {}}
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for task, obj, style in CASES:
            case = {}
            for label, config in (("on", SynthConfig()),
                                  ("off", SynthConfig.model_validate({"touch": {"enabled": False}}))):
                rows = []
                for seed in args.seeds:
                    path = tmp / f"{task}_{obj}_{style}_{seed}_{label}.mcap"
                    synthesize(task, object=obj, style=style, seed=seed, config=config, path=path)
                    rows.append(measure(path, spec))
                case[label] = {**pooled(rows), "demos": rows}
                print(task, label, f"{case[label]['disagree_pct_mean']:.1f} % mean disagreement", flush=True)
            results["cases"][f"{task}/{obj}/{style}"] = case
        if args.keep:
            results["keep"] = keep_table(args.keep_seeds, tmp)
    results["wall_s"] = round(time.monotonic() - t0, 1)
    args.out.write_text(dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()

"""Every public hand URDF of the dev dependencies (dexi-rs) through `t2r hands new` with zero edits, side by side
with the built-in LEAP hand: what was guessed, fingertip error on reachable targets, per-frame IK time, and F1 /
completion of `kinematic:contact` on synthetic picks (free mode, physics).

    python benchmarks/bench_hands.py [--out benchmarks/results/hands.json] [--seeds 10]

Picks: a pinch on the cube by the simulated person of each seed 1..N (N = --seeds), of the hand's side. One pick
decides little: a grasp is won or lost by a few millimetres (moving a mount by 3 mm turned one pick of the Allegro
from F1 78 to 29), and the built-in LEAP's F1 spans 0-74 over seeds 1-10. The F1 reported is pooled over the picks
(counts summed, the paper's aggregate), completion the mean; seed 1 alone is kept for comparison with earlier runs.

Mirrored picks (left hands): each right pick mirrored through the vertical plane through the cube's centre along
one of its faces (the cube maps onto itself; the human keypoints, wrist and tracked poses, and the goal, are
mirrored; the touch is anatomical and stays), replayed with the left hand. Scored like the right hand on the
original picks, a left hand that is the right one's mirror image scores the same: a gap is the derivation or the
URDF pair, not the demonstrations (a left and a right pick of one seed are different grasps).

Pinch reach: over the joint box (uniform samples, the best refined by bounded L-BFGS), the smallest distance
between the thumb's and the index's fingertip frames, between each and its target in the human's pinch (seed 1's
pick, the frame where the human's thumb and index tips are closest, scaled by the hand file's scale), and the
larger of the two tips' distances to the middle of those targets (where the pinch projection sends both).

Reachable targets: the robot's own keypoint frames at joint poses along 3 sequences between random poses
(scale 1, fixed wrist, no pinch or low-pass, collision avoidance off: random poses may interpenetrate), the
first 5 frames of each (cold start) left out. Per-frame time: the IK (fixed wrist) on 300 frames of the
simulated human hand moving through random poses, cold starts every 100 frames included.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import minimize

from t2r_toolkit.eval.evaluate import evaluate_demo
from t2r_toolkit.eval.metrics import aggregate
from t2r_toolkit.hands.scaffold import scaffold_hand
from t2r_toolkit.hands.spec import load_hand_spec
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.reference.ik import KinematicReference
from t2r_toolkit.reference.options import RetargetOptions

HANDS = {  # name -> URDF inside dexi-rs' hand assets
    "inspire_right": "inspire_hand/inspire_hand_right.urdf",
    "schunk_right": "schunk_hand/schunk_svh_hand_right.urdf",
    "allegrourdf_right": "allegro_hand/allegro_hand_right.urdf",
    "ability_right": "ability_hand/ability_hand_right.urdf",
    "shadow_right": "shadow_hand/shadow_hand_right.urdf",
    "leapurdf_right": "leap_hand/leap_hand_right.urdf",
    "fourier6_right": "fourier_hand/base_urdf/fourier_right_hand_6dof.urdf",
    "fourier12_right": "fourier_hand/base_urdf/fourier_right_hand_12dof.urdf",
    "ghand_right": "ghand:assets/models/urdf/ghand_right.urdf",  # the ghand package's LEAP V1 Kaizen
    "inspire_left": "inspire_hand/inspire_hand_left.urdf",
    "schunk_left": "schunk_hand/schunk_svh_hand_left.urdf",
    "allegrourdf_left": "allegro_hand/allegro_hand_left.urdf",
    "ability_left": "ability_hand/ability_hand_left.urdf",
    "shadow_left": "shadow_hand/shadow_hand_left.urdf",
    "leapurdf_left": "leap_hand/leap_hand_left.urdf",
    "fourier6_left": "fourier_hand/base_urdf/fourier_left_hand_6dof.urdf",
    "fourier12_left": "fourier_hand/base_urdf/fourier_left_hand_12dof.urdf",
}
TIPS = (4, 8, 12, 16, 20)


def human_keypoints(seed: int, frames: int, side: str = "right") -> np.ndarray:
    from t2r_toolkit.synth.human.hand import random_motion

    return random_motion(seed, frames, side=side)


def reachable_error_mm(spec, seed: int = 0) -> dict:
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed", scale=1.0, pinch=False, lowpass_cutoff_hz=0.0,
                                                   jump_m=1.0, collision=False))
    hand, model = ref.hand, ref.model
    data = mujoco.MjData(model)
    tips = [r for r, kp in enumerate(ref.spec.keypoints) if kp.human in TIPS]
    T_op_ik = np.linalg.inv(ref.T_ik_wrist0)
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(3):
        ref.reset()
        q0, q1 = rng.uniform(hand.lower, hand.upper), rng.uniform(hand.lower, hand.upper)
        for k, w in enumerate(np.linspace(0, 1, 60)):
            data.qpos[:] = ref.q_rest
            data.qpos[hand.qpos_adr] = (1 - w) * q0 + w * q1
            if ref.couplings is not None:
                ref.couplings.project(data.qpos)
            mujoco.mj_kinematics(model, data)
            pts = hand.keypoint_positions(data)
            kp = np.zeros((21, 3))
            kp[[5, 9, 17]] = [0, 0.022, 0.089], [0, 0, 0.092], [0, -0.038, 0.079]
            kp[ref.human_index] = pts @ T_op_ik[:3, :3].T + T_op_ik[:3, 3]
            ref.step(kp)
            if k >= 5:
                errors.append(1e3 * np.linalg.norm(ref.keypoint_positions()[tips] - pts[tips], axis=1).max())
    return {"median": float(np.median(errors)), "p95": float(np.percentile(errors, 95))}


def frame_ms(spec, keypoints: np.ndarray) -> float:
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed"))
    times = []
    for k, kp in enumerate(keypoints):
        if k % 100 == 0:
            ref.cold_start()
        t0 = time.perf_counter()
        ref.step(kp)
        times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times))


def score(spec, demos: list[Path]) -> dict:
    """F1 pooled over ``demos`` (seed 1 first), mean completion, and the first demo's alone."""
    evals = [evaluate_demo(demo, spec, mode="free", retargeter="kinematic:contact") for demo in demos]
    row = aggregate(e.preference for e in evals).row()
    first = evals[0].preference.row()
    return {"f1_pct": row["f1_pct"], "precision_pct": row["precision_pct"], "recall_pct": row["recall_pct"],
            "completion": float(np.mean([e.completion for e in evals])),
            "f1_pct_per_seed": [round(e.preference.row()["f1_pct"], 1) for e in evals],
            "completion_per_seed": [e.completion for e in evals],
            "seed1": {"f1_pct": first["f1_pct"], "completion": evals[0].completion}}


def mirrored_pick(demo_path: Path):
    """(mirrored demo, scene builder of the mirrored scene) of a right pick (see the module docstring)."""
    import dataclasses

    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.demo.reader import read_demo
    from t2r_toolkit.geometry import matrix_to_pose, pose_to_matrix
    from t2r_toolkit.sim.objects import scene_builder

    raw = read_demo(demo_path)
    build = scene_builder(prepare(raw, 30.0, touch=False).meta)
    inst = build(mujoco.MjSpec())
    T_obj = pose_to_matrix(inst.object.pose_world)
    axis = T_obj[:3, int(np.argmin(np.abs(T_obj[2, :3])))].copy()  # a horizontal face normal
    axis[2] = 0.0
    n, p0 = axis / np.linalg.norm(axis), T_obj[:3, 3].copy()
    M = np.eye(3) - 2 * np.outer(n, n)

    def point(p):
        return np.asarray(p, float) - 2 * ((np.asarray(p, float) - p0) @ n) * n

    flip_y = np.diag([1.0, -1.0, 1.0])  # operator frame: a right hand's mirror image is a left hand
    streams = dict(raw.streams)
    for topic, s in raw.streams.items():
        if topic.startswith("/human/keypoints"):
            data = (s.data.astype(float) @ flip_y).astype(s.data.dtype)
        elif topic.startswith("/human/wrist") or topic == "/object/pose":
            right = flip_y if topic.startswith("/human/wrist") else M
            out = []
            for pose in s.data.astype(float):
                T = pose_to_matrix(pose)
                T[:3, 3], T[:3, :3] = point(T[:3, 3]), M @ T[:3, :3] @ right
                out.append(matrix_to_pose(T))
            data = np.array(out, dtype=s.data.dtype)
        else:
            continue
        meta = {**s.meta, **({"side": "left"} if "side" in s.meta else {})}
        streams[topic] = dataclasses.replace(s, data=data, meta=meta)
    mirrored = dataclasses.replace(raw, streams=streams, metadata={**raw.metadata, "hand_side": "left"})

    def build_mirrored(scene):
        inst = build(scene)
        goal = dataclasses.replace(inst.goal, target_pos_world=tuple(map(float, point(inst.goal.target_pos_world))))
        return dataclasses.replace(inst, goal=goal)

    return mirrored, build_mirrored


def evaluate_in(demo, spec, build):
    """`evaluate_demo` (free mode, kinematic:contact) of a `Demo` in the scene ``build`` makes: (preference,
    completion)."""
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.eval.metrics import evaluate_contacts
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter
    from t2r_toolkit.sim.objects import task_object_geometry
    from t2r_toolkit.sim.reconstruct import Reconstructor

    demo = prepare(demo, 30.0, touch=False)
    geometry = task_object_geometry(build, demo.meta.object or "object")
    ref = run_retargeter(build_retargeter("kinematic:contact", spec, geometry=geometry), demo)
    out = Reconstructor(spec, build, mode="free").run(demo.t - demo.t[0], ref.q, ref.q_base, demo.object_pose)
    return evaluate_contacts(out.contact, demo.touch_on(spec), demo.t), out.completion


def score_mirrored(spec, mirrored: list) -> dict:
    evals = [evaluate_in(demo, spec, build) for demo, build in mirrored]
    return {"f1_pct": aggregate(e for e, _ in evals).row()["f1_pct"], "completion": float(np.mean([c for _, c in evals])),
            "f1_pct_per_seed": [round(e.row()["f1_pct"], 1) for e, _ in evals]}


def pinch_reach_mm(spec, human_pinch: np.ndarray, seed: int = 0, samples: int = 3000) -> dict:
    """Over the joint box: the smallest thumb-tip to index-tip distance, each tip's to its target in the human's
    pinch (``human_pinch`` (21, 3) operator frame, scaled by the hand file's scale), and the farther of the two tips
    from the point the pinch projection gives both (the middle of those targets) [mm]."""
    ref = KinematicReference(spec, RetargetOptions(wrist="fixed", collision=False))
    hand, model = ref.hand, ref.model
    rows = {int(kp.human): r for r, kp in enumerate(ref.spec.keypoints)}
    if 4 not in rows or 8 not in rows:
        return {}
    data = mujoco.MjData(model)
    T = ref.T_ik_wrist0
    targets = {h: T[:3, :3] @ (ref.options.scale * human_pinch[h]) + T[:3, 3] for h in (4, 8)}
    middle = 0.5 * (targets[4] + targets[8])  # where the pinch projection puts both tips' targets

    def tips(q):
        data.qpos[:] = ref.q_rest
        data.qpos[hand.qpos_adr] = q
        if ref.couplings is not None:
            ref.couplings.project(data.qpos)
        mujoco.mj_kinematics(model, data)
        p = hand.keypoint_positions(data)
        return p[rows[4]], p[rows[8]]

    costs = {"thumb_index": lambda q: float(np.linalg.norm(np.subtract(*tips(q)))),
             "thumb_to_human": lambda q: float(np.linalg.norm(tips(q)[0] - targets[4])),
             "index_to_human": lambda q: float(np.linalg.norm(tips(q)[1] - targets[8])),
             "both_to_pinch_point": lambda q: float(max(np.linalg.norm(p - middle) for p in tips(q)))}
    rng = np.random.default_rng(seed)
    qs = rng.uniform(hand.lower, hand.upper, (samples, hand.dof))
    out = {}
    for name, cost in costs.items():
        values = np.array([cost(q) for q in qs])
        best = min((minimize(cost, qs[i], method="L-BFGS-B", bounds=list(zip(hand.lower, hand.upper)))
                    for i in np.argsort(values)[:5]), key=lambda r: r.fun)
        out[name] = round(1e3 * float(min(best.fun, values.min())), 1)
    return out


def mirror_gap_mm(right, left, frames: int = 120) -> dict:
    """The left hand on the mirror image of the simulated human's right-hand motion against the right hand on that
    motion: the distance between the left hand's keypoint frames mirrored and the right hand's (fixed wrist, tips
    on their surface points, collision avoidance on) [mm], at rest (frame 0) and over the motion. An exact mirror
    pair scaffolded without a side-dependent guess gives 0."""
    flip_y = np.diag([1.0, -1.0, 1.0])
    motion = human_keypoints(0, frames, "right")
    out = []
    for spec, keypoints in ((right, motion), (left, motion @ flip_y)):
        ref = KinematicReference(spec, RetargetOptions(wrist="fixed", lowpass_cutoff_hz=0.0, tip_offset="surface"))
        T = np.linalg.inv(ref.T_ik_wrist0)
        humans = [int(kp.human) for kp in ref.spec.keypoints]
        points = []
        for kp in keypoints:
            ref.step(kp)
            p = ref.keypoint_positions() @ T[:3, :3].T + T[:3, 3]
            points.append({h: p[i] for i, h in enumerate(humans)})
        out.append(points)
    common = sorted(set(out[0][0]) & set(out[1][0]))
    gap = 1e3 * np.array([[np.linalg.norm(flip_y @ b[h] - a[h]) for h in common] for a, b in zip(*out)])
    return {"rest_max": round(float(gap[0].max()), 2), "median": round(float(np.median(gap)), 2),
            "p95": round(float(np.percentile(gap, 95)), 2)}


def human_pinch(demo_path: Path) -> np.ndarray:
    """(21, 3) the human's operator-frame keypoints where its thumb and index tips are closest."""
    from t2r_toolkit.demo.prepare import prepare

    kp = prepare(demo_path, 30.0, touch=False).keypoints
    return kp[int(np.argmin(np.linalg.norm(kp[:, 4] - kp[:, 8], axis=1)))]


def main() -> None:
    import dexi_rs

    from t2r_toolkit.synth import synthesize

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "hands.json")
    parser.add_argument("--seeds", type=int, default=10, help="picks per side: seeds 1..N")
    parser.add_argument("--hands", nargs="*", default=None,
                        help=f"a subset of {', '.join(HANDS)} (LEAP always; a left hand's mirror gap needs its right "
                             "hand in the run); their rows replace theirs in --out")
    args = parser.parse_args()
    hands = {name: HANDS[name] for name in (args.hands or HANDS)}
    assets = Path(dexi_rs.__file__).parent / "resources" / "assets" / "robots" / "hands"
    keypoints = {side: human_keypoints(0, 300, side) for side in ("right", "left")}
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        demos = {side: [Path(tmp) / f"pick_{side}_{seed}.mcap" for seed in range(1, args.seeds + 1)]
                 for side in ("right", "left")}
        for side, paths in demos.items():
            for seed, demo in enumerate(paths, start=1):
                synthesize("pick", object="cube", style="pinch", seed=seed, side=side, path=demo)
        mirrored = [mirrored_pick(demo) for demo in demos["right"]]
        pinch = {side: human_pinch(paths[0]) for side, paths in demos.items()}
        leap = get_plugins().hands.get("leap")
        rows["leap_right (built-in)"] = {"guessed": "hand-made", **score(leap, demos["right"]),
                                         "reachable_tip_error_mm": reachable_error_mm(leap),
                                         "pinch_reach_mm": pinch_reach_mm(leap, pinch["right"]),
                                         "frame_ms": frame_ms(leap, keypoints["right"]), "dof": leap.dof, "mimic": 0}
        specs = {}
        for name, urdf in sorted(hands.items(), key=lambda item: item[0].endswith("_left")):  # rights first
            package, _, inner = urdf.partition(":")
            path = (Path(importlib.util.find_spec(package).submodule_search_locations[0]) / inner if inner
                    else assets / urdf)
            result = scaffold_hand(name, path, Path(tmp) / name)
            spec = load_hand_spec(result.hand_file)
            rows[name] = {"urdf": urdf, "guessed": result.notes, "dof": spec.dof, "mimic": len(result.mimic),
                          **score(spec, demos[spec.side]), "reachable_tip_error_mm": reachable_error_mm(spec),
                          "pinch_reach_mm": pinch_reach_mm(spec, pinch[spec.side]),
                          "frame_ms": frame_ms(spec, keypoints[spec.side])}
            if spec.side == "left":
                rows[name]["mirrored_right_picks"] = score_mirrored(spec, mirrored)
                right = specs.get(name.replace("_left", "_right"))
                if right is not None:
                    rows[name]["mirror_gap_mm"] = mirror_gap_mm(right, spec)
            specs[name] = spec
            print(name, {k: v for k, v in rows[name].items() if k not in ("guessed", "urdf")}, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.hands and args.out.is_file():  # a subset: its rows replace theirs in the results, the rest stay
        rows = {**json.loads(args.out.read_text())["hands"], **rows}
    note = (f"2 shared cores, under load; F1 pooled over the picks of seeds 1..{args.seeds} (pinch, cube), "
            "completion their mean; seed1: the first pick alone")
    args.out.write_text(json.dumps({"hands": rows, "seeds": list(range(1, args.seeds + 1)), "note": note}, indent=2)
                        + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

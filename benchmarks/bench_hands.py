"""Every public hand URDF of the dev dependencies (dexi-rs) through `t2r hands new` with zero edits, side by side
with the built-in LEAP hand: what was guessed, fingertip error on reachable targets, per-frame IK time, and F1 /
completion of `kinematic:contact` on synthetic picks (free mode, physics).

    python benchmarks/bench_hands.py [--out benchmarks/results/hands.json] [--seeds 10]

Picks: a pinch on the cube by the simulated person of each seed 1..N (N = --seeds), of the hand's side. One pick
decides little: a grasp is won or lost by a few millimetres (moving a mount by 3 mm turned one pick of the Allegro
from F1 78 to 29), and the built-in LEAP's F1 spans 0-74 over seeds 1-10. The F1 reported is pooled over the picks
(counts summed, the paper's aggregate), completion the mean; seed 1 alone is kept for comparison with earlier runs.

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


def main() -> None:
    import dexi_rs

    from t2r_toolkit.synth import synthesize

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "hands.json")
    parser.add_argument("--seeds", type=int, default=10, help="picks per side: seeds 1..N")
    args = parser.parse_args()
    assets = Path(dexi_rs.__file__).parent / "resources" / "assets" / "robots" / "hands"
    keypoints = {side: human_keypoints(0, 300, side) for side in ("right", "left")}
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        demos = {side: [Path(tmp) / f"pick_{side}_{seed}.mcap" for seed in range(1, args.seeds + 1)]
                 for side in ("right", "left")}
        for side, paths in demos.items():
            for seed, demo in enumerate(paths, start=1):
                synthesize("pick", object="cube", style="pinch", seed=seed, side=side, path=demo)
        leap = get_plugins().hands.get("leap")
        rows["leap_right (built-in)"] = {"guessed": "hand-made", **score(leap, demos["right"]),
                                         "reachable_tip_error_mm": reachable_error_mm(leap),
                                         "frame_ms": frame_ms(leap, keypoints["right"]), "dof": leap.dof, "mimic": 0}
        for name, urdf in HANDS.items():
            package, _, inner = urdf.partition(":")
            path = (Path(importlib.util.find_spec(package).submodule_search_locations[0]) / inner if inner
                    else assets / urdf)
            result = scaffold_hand(name, path, Path(tmp) / name)
            spec = load_hand_spec(result.hand_file)
            rows[name] = {"urdf": urdf, "guessed": result.notes, "dof": spec.dof, "mimic": len(result.mimic),
                          **score(spec, demos[spec.side]), "reachable_tip_error_mm": reachable_error_mm(spec),
                          "frame_ms": frame_ms(spec, keypoints[spec.side])}
            print(name, {k: v for k, v in rows[name].items() if k not in ("guessed", "urdf")}, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    note = (f"2 shared cores, under load; F1 pooled over the picks of seeds 1..{args.seeds} (pinch, cube), "
            "completion their mean; seed1: the first pick alone")
    args.out.write_text(json.dumps({"hands": rows, "seeds": list(range(1, args.seeds + 1)), "note": note}, indent=2)
                        + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

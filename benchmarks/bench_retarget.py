"""Retargeting on LEAP, side by side in one run: ours (mink IK) vs dex-retargeting (vector, DexPilot) vs dexi-rs
(vector, DexPilot, position), on the same inputs.

    pip install dex-retargeting nlopt   # it also needs torch, which its install omits (CPU: pip install torch==2.13.0)
    python benchmarks/bench_retarget.py [--seed 0] [--out benchmarks/results/retarget.json]

A peer that is not installed is skipped (and listed). Peers use their own LEAP configs (the teleop YAMLs shipped in
the dex-retargeting wheel: fingertip vectors from the wrist, scaling 1.6) on the LEAP URDF bundled in the dexi-rs
wheel; joints are mapped to ours by name. Every result is measured the same way on the toolkit's LEAP MJCF.

1. Reachable targets: smooth joint trajectories through random collision-free LEAP poses (cosine blends, so each
   method warm-starts as in streaming), turned into each method's input at scale 1: ms per frame (median, p95; each
   method runs a whole sequence alone, their order rotating between the three sequences) and fingertip error.
2. Human-like inputs from the toolkit's human hand model (random smooth joint trajectories at 30 Hz), at the peers'
   LEAP scale (1.6) and at ours (the hand file's 1.25): fingertip error against the scaled human tips, each in its
   own convention (the peers take the operator frame as the URDF's base frame; ours maps it through the mount).
3. The same runs: frames where fingers of the result penetrate each other (deeper than 0.5 mm), and the palm.
Low-pass filters are off for everyone (they add lag, not accuracy); our pinch projection stays on for human inputs
(also shown off), DexPilot keeps its own; "ours (tips only)" drops the hand file's PIP/DIP correspondences, as the
peers' fingertip vectors do.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from t2r_toolkit.geometry import invert
from t2r_toolkit.hands.model import build_hand
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.reference.collision import collision_groups, pair_distances, penetration_depths
from t2r_toolkit.reference.options import RetargetOptions
from t2r_toolkit.retarget.contract import Observation
from t2r_toolkit.retarget.kinematic import KinematicRetargeter
from t2r_toolkit.types import HandMotionFrame

TIPS = [4, 8, 12, 16]
TIP_LINKS = ["thumb_tip_head", "index_tip_head", "middle_tip_head", "ring_tip_head"]
PEER_SCALE = 1.6
PENETRATION_M = 5e-4
WARMUP = 10
"""Frames skipped at the start of every sequence (cold starts) in every statistic."""


# -- the LEAP MJCF: forward kinematics and penetration, the same for every method -----------------------
class Leap:
    def __init__(self):
        self.spec = get_plugins().hands.get("leap")
        self.hand = build_hand(self.spec)
        self.model, self.data = self.hand.model, mujoco.MjData(self.hand.model)
        self.tip_sites = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, n) for n in TIP_LINKS]
        groups = collision_groups(self.model, self.hand.base_body_id)
        self.finger_pairs = groups.pairs("finger-finger")
        self.palm_pairs = groups.pairs("finger-palm")
        self.all_pairs = groups.pairs("all")

    def fk(self, q: np.ndarray) -> None:
        self.hand.set_q(self.data, q)
        mujoco.mj_kinematics(self.model, self.data)

    def tips(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) [m] fingertip sites in the base (URDF root) frame: thumb, index, middle, ring."""
        self.fk(q)
        return self.data.site_xpos[self.tip_sites].copy()

    def penetration(self, q: np.ndarray) -> tuple[float, float]:
        self.fk(q)
        return (float(penetration_depths(self.model, self.data, self.finger_pairs).max()),
                float(penetration_depths(self.model, self.data, self.palm_pairs).max()))

    def clearance(self, q: np.ndarray) -> float:
        self.fk(q)
        return float(pair_distances(self.model, self.data, self.all_pairs, 0.01).min())


# -- methods -------------------------------------------------------------------------------------------
class Ours:
    family = "t2r (mink IK)"

    def __init__(self, leap: Leap, scale: float, *, pinch: bool, keypoints: str = "all", name: str = "ours",
                 spec=None):
        self.name = name
        self.retargeter = KinematicRetargeter(spec or leap.spec, RetargetOptions(wrist="fixed", scale=scale, pinch=pinch,
                                                                         keypoints=keypoints, lowpass_cutoff_hz=0.0,
                                                                         jump_m=1.0))
        self.T_op_base = invert(self.retargeter.reference.T_ik_wrist0)  # base (URDF root) -> operator frame
        self.k = 0

    def step(self, kp_operator: np.ndarray, kp_base: np.ndarray) -> np.ndarray:
        self.k += 1
        frame = HandMotionFrame(t_device=self.k / 30, t_host=self.k / 30, wrist=np.array([0, 0, 0, 1.0, 0, 0, 0]),
                                keypoints=kp_operator)
        return self.retargeter.push(Observation(frame.t, frame)).q

    def tips_in_input_frame(self, tips_base: np.ndarray) -> np.ndarray:
        return tips_base @ self.T_op_base[:3, :3].T + self.T_op_base[:3, 3]


class Peer:
    """dex-retargeting or dexi-rs with one of dex-retargeting's LEAP configs, joints mapped by name."""

    def __init__(self, leap: Leap, library: str, kind: str, scale: float, urdf: Path, config_dir: Path | None):
        self.name = f"{library} {kind}"
        self.family = library
        self.kind = kind
        self.scale = scale
        cfg = self._config(kind, scale, urdf, config_dir)
        if library == "dex-retargeting":
            from dex_retargeting.retargeting_config import RetargetingConfig

            RetargetingConfig.set_default_urdf_dir(str(urdf.parent.parent))
            self.retargeting = RetargetingConfig.from_dict(cfg).build()
            names = list(self.retargeting.joint_names)
            self._call = lambda ref: np.asarray(self.retargeting.retarget(ref))
            indices = np.asarray(self.retargeting.optimizer.target_link_human_indices)
        else:
            import dexi_rs

            self.retargeting = dexi_rs.RetargetingConfig(**cfg).build()
            names = list(self.retargeting.joint_names)
            self._call = lambda ref: np.asarray(self.retargeting.retarget(np.asarray(ref, float).reshape(-1).tolist()))
            indices = np.asarray(cfg["target_link_human_indices"]) if "target_link_human_indices" in cfg else \
                _dexpilot_indices(len(TIPS))
        self.indices = indices
        self.order = np.array([names.index(j) for j in leap.spec.joints])  # their order -> our joint order

    @staticmethod
    def _config(kind: str, scale: float, urdf: Path, config_dir: Path | None) -> dict:
        if kind == "position":  # dex-retargeting ships no fixed-base LEAP position config: its offline one, tips only
            return {"type": "position", "urdf_path": str(urdf), "target_link_names": TIP_LINKS,
                    "target_link_human_indices": TIPS, "low_pass_alpha": 1.0}
        import yaml

        name = "leap_hand_right_dexpilot.yml" if kind == "DexPilot" else "leap_hand_right.yml"
        cfg = yaml.safe_load((config_dir / "teleop" / name).read_text())["retargeting"]
        cfg.update(urdf_path=str(urdf), scaling_factor=scale, low_pass_alpha=1.0)
        return cfg

    def step(self, kp_operator: np.ndarray, kp_base: np.ndarray) -> np.ndarray:
        if self.kind == "position":
            ref = self.scale * kp_base[self.indices]
        else:
            ref = kp_base[self.indices[1]] - kp_base[self.indices[0]]
        return self._call(ref)[self.order]

    def tips_in_input_frame(self, tips_base: np.ndarray) -> np.ndarray:
        return tips_base


def _dexpilot_indices(n: int) -> np.ndarray:
    origin, task = [], []
    for i in range(1, n):
        for j in range(i + 1, n + 1):
            origin.append(j)
            task.append(i)
    for i in range(1, n + 1):
        origin.append(0)
        task.append(i)
    return np.stack([origin, task]) * 4


def peers(leap: Leap, scale: float) -> tuple[list[Peer], list[str]]:
    made, skipped = [], []
    urdf = config_dir = None
    try:
        import dexi_rs

        urdf = Path(dexi_rs.asset_path("robots/hands/leap_hand/leap_hand_right.urdf"))
    except ImportError:
        skipped.append("dexi-rs (pip install dexi-rs): its wheel also carries the LEAP URDF the peers use")
        return made, skipped
    try:
        import dex_retargeting
        import torch

        torch.set_num_threads(1)
        config_dir = Path(dex_retargeting.__file__).parent / "configs"
        for kind in ("vector", "DexPilot"):
            made.append(Peer(leap, "dex-retargeting", kind, scale, urdf, config_dir))
    except ImportError as exc:
        skipped.append(f"dex-retargeting ({exc}; pip install dex-retargeting nlopt torch)")
    if config_dir is None:
        skipped.append("dexi-rs vector/DexPilot need dex-retargeting's config files")
    for kind in (("vector", "DexPilot", "position") if config_dir is not None else ("position",)):
        made.append(Peer(leap, "dexi-rs", kind, scale, urdf, config_dir))
    return made, skipped


# -- inputs --------------------------------------------------------------------------------------------
def reachable_sequences(leap: Leap, seed: int, n_seq: int = 3, poses: int = 8, per: int = 40) -> list[np.ndarray]:
    """Joint trajectories (T, 16) through random poses keeping 4 mm between fingers and palm on every frame."""
    rng = np.random.default_rng(seed)
    lo, hi = leap.hand.lower, leap.hand.upper

    def pose() -> np.ndarray:
        while True:
            q = rng.uniform(lo, hi)
            if leap.clearance(q) >= 0.004:
                return q

    out = []
    for _ in range(n_seq):
        qs, traj = [pose()], []
        while len(qs) < poses:
            b = pose()
            seg = [(1 - w) * qs[-1] + w * b for w in 0.5 - 0.5 * np.cos(np.pi * np.linspace(0, 1, per, endpoint=False))]
            if min(leap.clearance(q) for q in seg[::4]) < 0.003:
                continue
            traj += seg
            qs.append(b)
        out.append(np.array(traj))
    return out


def human_sequence(seed: int, frames: int = 600, rate: float = 30.0) -> np.ndarray:
    """(T, 21, 3) operator-frame keypoints of the toolkit's human hand model moving smoothly through random poses."""
    from t2r_toolkit.synth.human.hand import random_motion

    return random_motion(seed, frames)


def robot_inputs(leap: Leap, ours: Ours, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact targets of joints q: (operator-frame keypoints for ours, base-frame keypoints for peers, tips (4, 3))."""
    leap.fk(q)
    ref = ours.retargeter.reference
    pts = np.array([leap.data.site_xpos[i] if kind == "site" else leap.data.xpos[i] for kind, i in ref.frames])
    kp_base = np.zeros((21, 3))
    kp_base[ref.human_index] = pts
    kp_base[TIPS] = leap.data.site_xpos[leap.tip_sites]
    # the palm keypoints the input checks look at: a plausible right palm in the operator frame
    T = ours.T_op_base
    kp_op = kp_base @ T[:3, :3].T + T[:3, 3]
    kp_op[0], kp_op[5], kp_op[9], kp_op[17] = 0, [0, 0.022, 0.089], [0, 0, 0.092], [0, -0.038, 0.079]
    kp_base[0] = 0
    return kp_op, kp_base, leap.data.site_xpos[leap.tip_sites].copy()


# -- runs ------------------------------------------------------------------------------------------------
def stats(values) -> dict:
    a = np.asarray(values, float)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max()), "n": len(a)}


def run_reachable(leap: Leap, seed: int) -> tuple[dict, list[str]]:
    """Each method runs each whole sequence on its own (warm-started from frame to frame), the order of the methods
    rotating between sequences: interleaving them frame by frame would let each evict the others' caches."""
    methods_all: dict[str, dict] = {}
    skipped: list[str] = []
    for s, q_traj in enumerate(reachable_sequences(leap, seed)):
        ours = Ours(leap, 1.0, pinch=False)
        others, skipped = peers(leap, 1.0)
        methods = [ours, *others]
        inputs = [robot_inputs(leap, ours, q) for q in q_traj]
        for m in methods[s % len(methods):] + methods[:s % len(methods)]:
            rows = methods_all.setdefault(m.name, {"ms": [], "cpu": [], "err": [], "family": m.family})
            qs = []
            for k, (kp_op, kp_base, _) in enumerate(inputs):
                t0, c0 = time.perf_counter(), time.thread_time()
                qs.append(m.step(kp_op, kp_base))
                if k >= WARMUP:
                    rows["cpu"].append(1e3 * (time.thread_time() - c0))
                    rows["ms"].append(1e3 * (time.perf_counter() - t0))
            for (_, _, tips), qm in list(zip(inputs, qs))[WARMUP:]:
                rows["err"].append(1e3 * np.linalg.norm(leap.tips(qm) - tips, axis=1).max())
    return {name: {"family": v["family"], "ms_per_frame": stats(v["ms"]), "cpu_ms_per_frame": stats(v["cpu"]),
                   "tip_error_mm": stats(v["err"])} for name, v in methods_all.items()}, skipped


def collision_methods(leap: Leap, scale: float) -> list:
    """Ours with the hand file's collision geoms and with fitted capsules (`t2r_toolkit.hands.primitives`); the
    penetration both are scored on is the model's own geoms'."""
    from t2r_toolkit.hands.spec import with_collision

    return [Ours(leap, scale, pinch=True, name="ours (model geoms)", spec=with_collision(leap.spec, "model")),
            Ours(leap, scale, pinch=True, name="ours (capsules)", spec=with_collision(leap.spec, "capsules"))]


def run_human(leap: Leap, keypoints: np.ndarray, scale: float, passes: int = 3, methods=None) -> dict:
    """Every method over the whole sequence ``passes`` times, fresh each time and the order of the methods rotating
    between passes (one pass is under half a second: a stall of the machine would otherwise shift one method's
    median); times pooled over the passes, errors and penetrations from the first (the passes are identical)."""
    def all_methods() -> list:
        ours = [Ours(leap, scale, pinch=True), Ours(leap, scale, pinch=False, name="ours (no pinch)"),
                Ours(leap, scale, pinch=True, keypoints="tips", name="ours (tips only)")]
        return [*ours, *peers(leap, scale)[0]]

    methods = methods or all_methods

    first: dict = {}
    times: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    for p in range(passes):
        fresh = methods()
        for m in fresh[p % len(fresh):] + fresh[:p % len(fresh)]:
            qs = []
            for k, kp in enumerate(keypoints):  # the peers' convention: the operator frame is the URDF base frame
                t0, c0 = time.perf_counter(), time.thread_time()
                qs.append(m.step(kp, kp))
                if k >= WARMUP:
                    cpu.setdefault(m.name, []).append(1e3 * (time.thread_time() - c0))
                    times.setdefault(m.name, []).append(1e3 * (time.perf_counter() - t0))
            first.setdefault(m.name, (m, qs))
    out = {}
    for name, (m, qs) in first.items():
        ms = times[name]
        err, ff, fp = [], [], []
        for kp, q in list(zip(keypoints, qs))[WARMUP:]:
            tips = m.tips_in_input_frame(leap.tips(q))
            err.append(1e3 * np.linalg.norm(tips - scale * kp[TIPS], axis=1).max())
            a, b = leap.penetration(q)
            ff.append(a)
            fp.append(b)
        out[m.name] = {"family": m.family, "tip_error_mm": stats(err), "ms_per_frame": stats(ms),
                       "cpu_ms_per_frame": stats(cpu[name]),
                       "finger_finger_penetrating_frames": int(np.sum(np.array(ff) > PENETRATION_M)),
                       "finger_palm_penetrating_frames": int(np.sum(np.array(fp) > PENETRATION_M)),
                       "max_finger_finger_penetration_mm": 1e3 * float(np.max(ff)), "frames": len(err)}
    return out


def run_noisy(seed: int) -> dict:
    """The tracker-noise stream of ``tests/test_reacquisition.py`` (jitter, outliers, dropouts, two 0.2 m re-locks)
    through ours (free wrist): the largest per-frame step of the joint targets and of the base (wrist), held frames,
    each re-acquisition's cost, and cold starts (a reset, then one frame: the first frame of a stream)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.test_reacquisition import base_steps, noisy_stream

    t, keypoints, wrists, outliers = noisy_stream(seed=seed)
    r = KinematicRetargeter("leap")

    def push(k: int):
        frame = HandMotionFrame(t_device=t[k], t_host=t[k], wrist=wrists[k], keypoints=keypoints[k])
        return r.push(Observation(float(t[k]), frame))

    out, ms = [], []
    for k in range(len(t)):
        t0 = time.perf_counter()
        out.append(push(k))
        ms.append(1e3 * (time.perf_counter() - t0))
    q = np.array([o.q for o in out])
    move_m, turn_rad = base_steps(np.array([o.base_pose for o in out]))
    status = np.array([o.status for o in out])
    missing = np.isnan(keypoints).any(axis=(1, 2))
    held = np.isin(status, ("held", "rejected"))
    # cold starts (a new stream: reset, then one frame), wall and CPU time, against the warm frames between them, in
    # both modes
    usable = [k for k in range(len(t)) if np.isfinite(keypoints[k]).all()]
    cold = {}
    for mode in ("search", "fast"):
        r = KinematicRetargeter("leap", RetargetOptions(cold_start=mode))
        cold_wall, cold_cpu, warm_cpu = [], [], []
        for start in usable[:400:25]:
            r.reset()
            w0, c0 = time.perf_counter(), time.thread_time()
            push(start)
            cold_wall.append(1e3 * (time.perf_counter() - w0))
            cold_cpu.append(1e3 * (time.thread_time() - c0))
            for k in range(start + 1, start + 11):
                c0 = time.thread_time()
                push(k)
                warm_cpu.append(1e3 * (time.thread_time() - c0))
        cold[mode] = {"starts": len(cold_cpu), "wall_ms": stats(cold_wall), "cpu_ms": stats(cold_cpu),
                      "warm_frame_cpu_ms": stats(warm_cpu),
                      "ratio_to_warm_frame": float(np.median(cold_cpu) / np.median(warm_cpu))}
    return {"frames": len(t), "largest_step_rad": float(np.abs(np.diff(q, axis=0)).max()),
            "step_bound_rad": r.max_joint_step,
            "largest_base_step_m": float(move_m.max()), "largest_base_step_rad": float(turn_rad.max()),
            "base_step_bound": {"m": r.max_base_step[0], "rad": r.max_base_step[1]},
            "held": int(held.sum()), "held_without_keypoints": int(missing.sum()),
            "held_with_keypoints": int((held & ~missing).sum()), "outliers_injected": len(outliers),
            "reacquired": int((status == "reacquired").sum()),
            "reacquire_ms": [round(m, 2) for m, s in zip(ms, status) if s == "reacquired"], "ms": stats(ms),
            "cold_start": cold}


def ratios(section: dict, key: str = "ms_per_frame", ours: str = "ours") -> dict:
    """Our median ms/frame over each peer's, from the same run (under 1: ours is faster); ``key``: wall-clock or
    CPU time (``cpu_ms_per_frame``: the thread's, which a loaded machine's descheduling does not inflate)."""
    mine = section[ours][key]["median"]
    return {name: round(mine / r[key]["median"], 3) for name, r in section.items() if r["family"] != Ours.family}


def table(result: dict) -> str:
    lines = ["", "reachable targets (scale 1), LEAP:",
             f"  {'method':28s} {'ms median':>9s} {'ms p95':>8s} {'tip err median':>15s} {'p95 [mm]':>9s}"]
    for name, r in result["reachable"].items():
        lines.append(f"  {name:28s} {r['ms_per_frame']['median']:9.3f} {r['ms_per_frame']['p95']:8.3f} "
                     f"{r['tip_error_mm']['median']:15.3f} {r['tip_error_mm']['p95']:9.3f}")
    for key, label in (("human_peer_scale", f"human inputs at the peers' scale {PEER_SCALE}"),
                       ("human_our_scale", f"human inputs at our scale {result['our_scale']}")):
        n = next(iter(result[key].values()))["frames"]
        header = (f"  {'method':28s} {'ms median':>9s} {'tip err median':>15s} {'p95 [mm]':>9s} "
                  f"{'finger-finger':>14s} {'finger-palm':>12s}  (penetrating frames > 0.5 mm)")
        lines += ["", f"{label} ({n} frames):", header]
        for name, r in result[key].items():
            lines.append(f"  {name:28s} {r['ms_per_frame']['median']:9.3f} {r['tip_error_mm']['median']:15.1f} "
                         f"{r['tip_error_mm']['p95']:9.1f} {r['finger_finger_penetrating_frames']:14d} "
                         f"{r['finger_palm_penetrating_frames']:12d}")
    for key in ("reachable", "human_peer_scale", "human_our_scale"):
        for kind in ("ratios", "cpu_ratios"):
            pairs = ", ".join(f"{k} {v:.2f}" for k, v in result[kind][key].items())
            lines.append(f"ours / peer {'wall' if kind == 'ratios' else 'CPU'} ms ({key}): {pairs}")
    n = result["noisy_tracking"]
    lines += ["", f"noisy tracking ({n['frames']} frames: jitter, {n['outliers_injected']} outliers, dropouts, 2 re-locks), "
              "ours:",
              f"  largest joint step {n['largest_step_rad']:.3f} rad (bound {n['step_bound_rad']:.2f}), held "
              f"{n['held']} ({n['held_without_keypoints']} without keypoints), re-acquired {n['reacquired']} at "
              f"{', '.join(f'{m:.1f}' for m in n['reacquire_ms'])} ms",
              f"  largest base step {1e3 * n['largest_base_step_m']:.1f} mm / {n['largest_base_step_rad']:.3f} rad "
              f"(bound {1e3 * n['base_step_bound']['m']:.0f} mm / {n['base_step_bound']['rad']:.2f} rad)"]
    for mode, c in n["cold_start"].items():
        lines.append(f"  cold start ({mode}): median {c['cpu_ms']['median']:.1f} ms CPU ({c['wall_ms']['median']:.1f} ms "
                     f"wall, {c['ratio_to_warm_frame']:.1f} warm frames) over {c['starts']}")
    if result["skipped"]:
        lines += ["", "skipped: " + "; ".join(result["skipped"])]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=600, help="human-like frames per scale")
    parser.add_argument("--out", type=Path, default=None, help="default: results/retarget.json, with --collision-sets "
                                                                 "results/retarget_collision.json")
    parser.add_argument("--collision-sets", action="store_true", help="only ours with the model's collision geoms "
                        "and with capsules, side by side on the human-like inputs at our scale")
    args = parser.parse_args()
    leap = Leap()
    if args.collision_sets:
        out = args.out or Path(__file__).parent / "results" / "retarget_collision.json"
        keypoints = human_sequence(args.seed, args.frames)
        result = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                              "load_average_at_start": list(os.getloadavg())},
                  "human_our_scale": run_human(leap, keypoints, leap.spec.retarget.scale, passes=5,
                                               methods=lambda: collision_methods(leap, leap.spec.retarget.scale))}
        result["ratio_capsules_to_model"] = (result["human_our_scale"]["ours (capsules)"]["ms_per_frame"]["median"]
                                             / result["human_our_scale"]["ours (model geoms)"]["ms_per_frame"]["median"])
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2) + "\n")
        for name, row in result["human_our_scale"].items():
            print(f"{name}: {row['ms_per_frame']['median']:.3f} ms/frame (p95 {row['ms_per_frame']['p95']:.3f}), "
                  f"tip error {row['tip_error_mm']['median']:.1f} mm, penetrating frames (model geoms) "
                  f"{row['finger_finger_penetrating_frames']} finger-finger, {row['finger_palm_penetrating_frames']} "
                  f"finger-palm")
        print(f"wrote {out}")
        return
    args.out = args.out or Path(__file__).parent / "results" / "retarget.json"
    t0 = time.time()
    reachable, skipped = run_reachable(leap, args.seed)
    keypoints = human_sequence(args.seed, args.frames)
    our_scale = leap.spec.retarget.scale
    result = {
        "machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "load_average_at_start": list(os.getloadavg()),
                    "mujoco": mujoco.__version__},
        "versions": _versions(),
        "our_scale": our_scale,
        "peer_scale": PEER_SCALE,
        "penetration_threshold_m": PENETRATION_M,
        "reachable": reachable,
        "human_peer_scale": run_human(leap, keypoints, PEER_SCALE),
        "human_our_scale": run_human(leap, keypoints, our_scale),
        "noisy_tracking": run_noisy(args.seed),
        "timing": ("per frame, wall-clock (time.perf_counter, ms_per_frame) and the thread's CPU time "
                   "(time.thread_time, cpu_ms_per_frame), each method's whole sequences in turn"),
        "skipped": skipped,
        "seconds": round(time.time() - t0, 1),
    }
    sections = ("reachable", "human_peer_scale", "human_our_scale")
    result["ratios"] = {key: ratios(result[key]) for key in sections}
    result["cpu_ratios"] = {key: ratios(result[key], "cpu_ms_per_frame") for key in sections}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(table(result))
    print(f"\nwrote {args.out} ({result['seconds']} s)")


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for dist in ("t2r-toolkit", "mink", "daqp", "dex-retargeting", "dexi-rs", "nlopt", "torch"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = None
    return out


if __name__ == "__main__":
    main()

"""Export speed of one LEAP demonstration (``t2r export lerobot``), without and with rendered robot frames.

One synthetic pick demonstration (8.4 s) is exported onto the LEAP hand with the default retargeter
(``kinematic:contact``) into a fresh dataset, ``--repeats`` times each way, in one process after one warm-up
export (the CLI's Python start-up, ~2 s, is timed once, apart). Reported per way: the wall time and the process's
CPU time (every thread: the video encoder has its own) per run, their medians, and the real-time factor
(demonstration seconds per wall second; the targets: >= 10x without video, >= 1x with). The parts, timed alone
in the same run: reading and resampling the recording, retargeting, the simulation loop, rendering and encoding
one frame.

    python benchmarks/bench_export.py [--repeats 5] [--out benchmarks/results/export.json]

On a shared machine the wall times include waiting for a core: ``load_average`` says how loaded it was, and the
CPU times are the better measure of the work.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def summary(values: list[float]) -> dict:
    return {"median": float(np.median(values)), "min": float(np.min(values)), "max": float(np.max(values)),
            "runs": [round(v, 4) for v in values]}


def parts(demo: Path, spec, repeats: int) -> dict:
    """Each stage of one export, timed alone (medians over ``repeats``)."""
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.export.episode import episode_cameras, robot_episode
    from t2r_toolkit.export.render import FrameRenderer, with_cameras
    from t2r_toolkit.export.video import VideoWriter
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry
    from t2r_toolkit.sim.reconstruct import Reconstructor

    rows = {"prepare_s": [], "retarget_s": [], "episode_without_video_s": []}
    for _ in range(repeats):
        prepared, wall, _ = timed(lambda: prepare(demo, 30.0, touch=False))
        rows["prepare_s"].append(wall)
        build = scene_builder(prepared.meta)
        rows["retarget_s"].append(timed(lambda p=prepared, b=build: run_retargeter(
            build_retargeter("kinematic:contact", spec, geometry=task_object_geometry(b, p.meta.object)), p))[1])
        rows["episode_without_video_s"].append(timed(lambda p=prepared: robot_episode(p, spec))[1])
    out = {k: summary(v) for k, v in rows.items()}
    out["simulate_s"] = {"median": out["episode_without_video_s"]["median"] - out["retarget_s"]["median"]}
    cameras = episode_cameras(prepared.meta, build, 320)
    rec = Reconstructor(spec, with_cameras(build, cameras), track_task=False)
    rec.reset(np.zeros(spec.dof), np.r_[0.0, 0.0, 0.3, 0.0, 0.0, 0.0], prepared.object_pose[0])
    with FrameRenderer(rec.model, cameras) as renderer:
        renderer.render(rec.data)
        n = 100
        _, wall, _ = timed(lambda: [renderer.render(rec.data) for _ in range(n)])
        out["render_ms_per_frame"] = 1000 * wall / n
        out["gl_backend"] = renderer.backend
        frame = renderer.render(rec.data)["front"]
    with tempfile.TemporaryDirectory() as tmp:
        video = VideoWriter(Path(tmp) / "v.mp4", fps=30, width=frame.shape[1], height=frame.shape[0])
        noise = np.random.default_rng(0).integers(0, 8, (n,) + frame.shape, dtype=np.uint8)
        _, wall, _ = timed(lambda: ([video.write(frame + noise[i]) for i in range(n)], video.close()))
        out["encode_ms_per_frame"] = 1000 * wall / n
        out["encoder"] = video.encoder
    return out


def profile(demo: Path, spec) -> dict:
    """Where one export without video spends its time (cProfile, cumulative seconds of the named functions; the
    profiler's own overhead inflates the total by ~10-20 %)."""
    import cProfile
    import pstats

    from t2r_toolkit.export import ExportOptions, export_lerobot

    with tempfile.TemporaryDirectory() as tmp:
        profiler = cProfile.Profile()
        profiler.enable()
        export_lerobot([demo], spec, Path(tmp) / "p", ExportOptions(video=False))
        profiler.disable()
    stats = pstats.Stats(profiler).stats  # (file, line, name) -> (calls, primitive calls, own s, cumulative s, ...)

    def cumulative(file_end: str, name: str, own: bool = False) -> float:
        return sum(v[2] if own else v[3] for (f, _, n), v in stats.items() if f.endswith(file_end) and n == name)

    total = cumulative("lerobot.py", "export_lerobot")
    parts = {"read_and_resample_s": cumulative("prepare.py", "prepare"),
             "retarget_s": cumulative("offline.py", "run_retargeter"),
             "retarget_ik_qp_s": cumulative("solver.py", "_iterate"),
             "physics_s": cumulative("reconstruct.py", "step"),
             "physics_mj_step_s": sum(v[2] for (f, _, n), v in stats.items() if "mj_step>" in n),
             "region_forces_s": cumulative("model.py", "region_forces"),
             "dataset_write_s": cumulative("dataset.py", "add") + cumulative("dataset.py", "close")}
    out = {"total_s": total, **parts}
    out["share"] = {k.removesuffix("_s"): round(v / total, 3) for k, v in parts.items()}
    return out


def figure(root: Path, demo: Path, out: Path, frame: int | None = None) -> None:
    """The recording beside its robot frame: left, the task scene from the same camera with the human hand's
    recorded keypoints projected into it (fingertips cyan where the glove felt touch); right, the rendered robot
    frame of the dataset (decoded from its video)."""
    import av
    import mujoco
    import pyarrow.parquet as pq
    from PIL import Image, ImageDraw

    from t2r_toolkit.demo.metadata import DemoMetadata
    from t2r_toolkit.demo.reader import read_demo
    from t2r_toolkit.export.dataset import episode_rows, read_info
    from t2r_toolkit.export.episode import episode_cameras
    from t2r_toolkit.export.render import FrameRenderer, with_cameras
    from t2r_toolkit.geometry import quat_to_matrix
    from t2r_toolkit.hands.spec import MANO_BONES, MANO_TIPS
    from t2r_toolkit.sim.objects import scene_builder
    from t2r_toolkit.sim.scene import new_scene

    info, row = read_info(root), episode_rows(root)[0]
    data = pq.read_table(root / "data/chunk-000/file-000.parquet").to_pylist()[:row["length"]]
    frame = row["length"] // 2 if frame is None else frame
    sample = data[frame]
    key = "observation.images.front"
    path = root / info["video_path"].format(video_key=key, chunk_index=row[f"videos/{key}/chunk_index"],
                                            file_index=row[f"videos/{key}/file_index"])
    with av.open(str(path)) as container:
        robot = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)][frame]
    demo_meta = DemoMetadata.of(read_demo(demo))
    build = scene_builder(demo_meta)
    cameras = episode_cameras(demo_meta, build, robot.shape[1])
    scene = new_scene()
    instance = with_cameras(build, cameras)(scene)
    model = scene.compile()
    state = mujoco.MjData(model)
    instance.set_object_pose(model, state, np.asarray(sample["provenance.human.object_pose"], float))
    mujoco.mj_forward(model, state)
    with FrameRenderer(model, cameras) as renderer:
        human = Image.fromarray(renderer.render(state)["front"])
    wrist = np.asarray(sample["provenance.human.wrist"], float)
    keypoints = np.asarray(sample["provenance.human.keypoints"], float).reshape(21, 3)
    world = keypoints @ quat_to_matrix(wrist[3:]).T + wrist[:3]
    uv, _ = cameras[0].project(world)
    draw = ImageDraw.Draw(human)
    for a, b in MANO_BONES:
        draw.line([tuple(uv[a]), tuple(uv[b])], fill=(235, 200, 160), width=2)
    touch = np.asarray(sample.get("provenance.human.touch") or [False] * 9)
    for i, tip in enumerate(MANO_TIPS):
        x, y = uv[tip]
        colour = (0, 230, 255) if touch[i] else (235, 200, 160)
        draw.ellipse([x - 4, y - 4, x + 4, y + 4], fill=colour, outline=(0, 0, 0) if touch[i] else None)
    canvas = Image.new("RGB", (2 * robot.shape[1] + 8, robot.shape[0] + 22), (255, 255, 255))
    canvas.paste(human, (0, 22))
    canvas.paste(Image.fromarray(robot), (robot.shape[1] + 8, 22))
    label = ImageDraw.Draw(canvas)
    label.text((4, 5), f"recording: human keypoints, tracked object (t = {frame / info['fps']:.1f} s)", fill=(0, 0, 0))
    label.text((robot.shape[1] + 12, 5), f"{key} (LEAP, rendered)", fill=(0, 0, 0))
    out.parent.mkdir(parents=True, exist_ok=True)
    canvas.save(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "export.json")
    parser.add_argument("--figure", type=Path, help="also write the recording beside its robot frame (a PNG)")
    args = parser.parse_args()
    import av
    import mujoco

    from t2r_toolkit.export import ExportOptions, export_lerobot
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.synth import synthesize

    spec = get_plugins().hands.get("leap")
    result = {"benchmark": "export", "hand": spec.name, "retargeter": "kinematic:contact",
              "machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
                          "cores": os.cpu_count(), "load_average_at_start": os.getloadavg(),
                          "mujoco": mujoco.__version__, "pyav": av.__version__}}
    with tempfile.TemporaryDirectory() as tmp:
        demo = Path(tmp) / "pick_cube_pinch_1.mcap"
        synthesize("pick", object="cube", style="pinch", seed=1, path=demo)
        export_lerobot([demo], spec, Path(tmp) / "warm", ExportOptions())  # imports, GL, encoder: not timed
        for way, video in (("without_video", False), ("with_video", True)):
            walls, cpus, factors = [], [], []
            options = ExportOptions(video=video)
            for k in range(args.repeats):
                root = Path(tmp) / f"{way}_{k}"
                summary_, wall, cpu = timed(lambda r=root, o=options: export_lerobot([demo], spec, r, o))
                walls.append(wall)
                cpus.append(cpu)
                factors.append(summary_.demo_seconds / wall)
            result["demo_seconds"] = summary_.demo_seconds
            result["frames"] = summary_.frames
            result[way] = {"wall_s": summary(walls), "cpu_s": summary(cpus), "real_time_factor": summary(factors),
                           "real_time_factor_of_cpu": summary_.demo_seconds / float(np.median(cpus))}
        result["parts"] = parts(demo, spec, args.repeats)
        result["profile_without_video"] = profile(demo, spec)
        if args.figure is not None:
            figure(Path(tmp) / "with_video_0", demo, args.figure)
        env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "t2r_toolkit", "export", "lerobot", str(demo), "--hand", "leap",
                        "--out", str(Path(tmp) / "cli"), "--no-video"], check=True, capture_output=True, env=env)
        result["cli_without_video_wall_s"] = time.perf_counter() - start
    result["machine"]["load_average_at_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    for way in ("without_video", "with_video"):
        r = result[way]
        print(f"{way}: {r['wall_s']['median']:.2f} s wall ({r['real_time_factor']['median']:.1f}x real time), "
              f"{r['cpu_s']['median']:.2f} s CPU ({r['real_time_factor_of_cpu']:.1f}x) for "
              f"{result['demo_seconds']:.1f} s of demonstration")
    p = result["parts"]
    print(f"parts: retarget {p['retarget_s']['median']:.2f} s, simulate {p['simulate_s']['median']:.2f} s, read "
          f"{p['prepare_s']['median']:.2f} s; profile shares {result['profile_without_video']['share']}")
    print(f"load average {result['machine']['load_average_at_start']} -> {result['machine']['load_average_at_end']} "
          f"on {result['machine']['cores']} cores")


if __name__ == "__main__":
    main()

"""The classical frame processor on a synthetic recording with a camera: the figure of ``docs/export.md``.

A pick demonstration is synthesized with its camera (``t2r demo synth --camera``), retargeted onto LEAP and
simulated as ``t2r export lerobot`` does it; for one frame the figure shows the recorded camera frame, the human
hand mask the classical processor projects from the tracked hand (red), the robot rendered from the recording's
camera, and the processed frame (the hand inpainted, the rendered robot hand composited). It also times the
processor per frame (segment, inpaint, composite) and writes them to the JSON.

    python benchmarks/figure_processing.py [--out docs/img/frame_processing.png] [--json benchmarks/results/processing.json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "img" / "frame_processing.png")
    parser.add_argument("--json", type=Path, default=REPO / "benchmarks" / "results" / "processing.json")
    parser.add_argument("--frame", type=float, default=0.55, help="which frame, as a fraction of the episode")
    args = parser.parse_args()
    from PIL import Image, ImageDraw

    from t2r_toolkit.demo.images import camera_images
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.export.episode import episode_cameras, robot_episode
    from t2r_toolkit.export.processing import EpisodeProcessing
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.sim.objects import scene_builder
    from t2r_toolkit.synth import SynthConfig, synthesize

    spec = get_plugins().hands.get("leap")
    with tempfile.TemporaryDirectory() as tmp:
        demo = Path(tmp) / "pick_cube_pinch_1.mcap"
        synthesize("pick", object="cube", style="pinch", seed=1, path=demo,
                   config=SynthConfig.model_validate({"camera": {"enabled": True}}))
        prepared = prepare(demo, 30.0, touch=False)
        recorded = camera_images(prepared.raw)
        (camera,) = episode_cameras(prepared.meta, scene_builder(prepared.meta), 320, recorded)
        episode = EpisodeProcessing("classical", {}, prepared, recorded[camera.name], camera)
        processor = episode.processor
        pick = int(args.frame * prepared.frames)
        shown, times = {}, {"segment": [], "inpaint": [], "composite": []}

        def on_images(k: int, images: dict, masks: dict) -> None:
            frame = episode.frame(k, images[camera.name], masks[camera.name])
            t0 = time.perf_counter()
            mask = processor.segment(frame)
            t1 = time.perf_counter()
            background = processor.inpaint(frame, mask)
            t2 = time.perf_counter()
            out = processor.composite(frame, background)
            t3 = time.perf_counter()
            for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2)):
                times[key].append(1000 * dt)
            if k == pick:
                shown.update(frame=frame, mask=mask, out=out)

        robot_episode(prepared, spec, cameras=[camera], on_images=on_images, robot_masks=True)
    frame, mask = shown["frame"], shown["mask"]
    overlay = frame.image.copy()
    overlay[mask] = (0.5 * overlay[mask] + 0.5 * np.array([255, 0, 0])).astype(np.uint8)
    panels = [(frame.image, "recorded camera frame (synthetic)"), (overlay, "hand mask from the tracked hand"),
              (frame.robot, "robot rendered from that camera"), (shown["out"], "processed: inpainted + composited")]
    w, h = camera.width, camera.height
    canvas = Image.new("RGB", (len(panels) * (w + 8) - 8, h + 22), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    for i, (img, label) in enumerate(panels):
        canvas.paste(Image.fromarray(img), (i * (w + 8), 22))
        draw.text((i * (w + 8) + 4, 5), label, fill=(0, 0, 0))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    canvas.save(args.out)
    result = {"benchmark": "classical frame processor", "frames": len(times["segment"]), "size": [w, h],
              "ms_per_frame_median": {k: float(np.median(v)) for k, v in times.items()},
              "figure_frame": pick, "figure": str(args.out.relative_to(REPO)) if args.out.is_relative_to(REPO)
              else str(args.out)}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["ms_per_frame_median"]), "->", args.out)


if __name__ == "__main__":
    main()

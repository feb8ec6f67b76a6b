"""Pretrain the geometry encoder that `t2r distill` uses by default and ship it in the package.

    python benchmarks/pretrain_pointnet.py            # writes t2r_toolkit/distill/shipped/pointnet.pt (+ its report)

The objective and the shapes are `t2r_toolkit.distill.geometry.pretrain_encoder`'s: bounding-box extents and kind
from 256 surface points, over random primitives and the task catalogue's objects at 0.6-1.4x; scored on 500
shapes it never saw. Writes ``benchmarks/results/pointnet_pretrain.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from t2r_toolkit.distill.geometry import SHIPPED_ENCODER, pretrain_encoder

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shapes", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=SHIPPED_ENCODER)
    args = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    encoder, report = pretrain_encoder(shapes=args.shapes, steps=args.steps, seed=args.seed,
                                       progress=lambda d, n: print(f"pretrain {d}/{n}", flush=True) if d % 250 == 1 else None)
    wall = time.perf_counter() - t0
    doc = {**report.as_dict(), "shapes": args.shapes, "seed": args.seed, "wall_s": wall}
    torch.save({"state": encoder.state_dict(), "report": doc}, args.out)
    (ROOT / "benchmarks" / "results" / "pointnet_pretrain.json").write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc), f"-> {args.out} ({args.out.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()

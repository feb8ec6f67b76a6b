"""PNG figures drawn with Pillow: contact timelines (the paper's temporal-agreement figure)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

LANES = (("human", (255, 170, 0)), ("reconstructed", (40, 160, 220)), ("real", (120, 120, 120)))


def contact_timeline_png(path: str | Path, t: np.ndarray, regions: Sequence[str], *, human: np.ndarray,
                         robot: np.ndarray, real: np.ndarray | None = None, title: str = "",
                         width: int = 1000) -> Path:
    """One row per region, one lane per source (human, reconstructed, real when present), time on x [s]."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default()
    sources = [("human", human), ("reconstructed", robot)] + ([("real", real)] if real is not None else [])
    colours = dict(LANES)
    lane_h, gap, left, top = 9, 8, 110, 34
    row_h = len(sources) * lane_h + gap
    height = top + len(regions) * row_h + 40
    img = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(img)
    draw.text((left, 8), title, fill="black", font=font)
    t = np.asarray(t, float)
    span = max(float(t[-1] - t[0]), 1e-9)
    x = left + (t - t[0]) / span * (width - left - 20)
    for k, region in enumerate(regions):
        y0 = top + k * row_h
        draw.text((8, y0 + 2), region, fill="black", font=font)
        for lane, (name, seq) in enumerate(sources):
            ya = y0 + lane * lane_h
            draw.rectangle([left, ya, width - 20, ya + lane_h - 2], fill=(240, 240, 240))
            on = np.asarray(seq, bool)[:, k]
            edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
            for start, stop in zip(edges[::2], edges[1::2]):
                x1 = x[min(stop, len(x) - 1)] if stop < len(x) else width - 20
                draw.rectangle([x[start], ya, max(x1, x[start] + 1), ya + lane_h - 2], fill=colours[name])
    y = top + len(regions) * row_h + 6
    draw.text((left, y), "0 s", fill="black", font=font)
    draw.text((width - 60, y), f"{span:.1f} s", fill="black", font=font)
    for i, (name, _) in enumerate(sources):
        draw.rectangle([left + 150 + i * 150, y + 2, left + 160 + i * 150, y + 10], fill=colours[name])
        draw.text((left + 165 + i * 150, y), name, fill="black", font=font)
    path = Path(path)
    img.save(path)
    return path

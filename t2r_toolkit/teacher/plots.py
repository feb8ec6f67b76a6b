"""Reward curves as a PNG (Pillow, like `t2r_toolkit.eval.plots`): one panel per series, iterations on x.

Each panel's y range is the 1st-99th percentile of its values (outliers are drawn at the edge), so one exploding
step does not flatten every other curve."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

COLOURS = ((40, 120, 200), (220, 110, 20), (60, 160, 70), (180, 50, 60), (120, 80, 170), (100, 100, 100),
           (0, 170, 170), (200, 60, 160), (150, 120, 30), (20, 60, 120))
DEFAULT_KEYS = ("reward/total", "reward/object", "reward/tactile", "reward/action", "curriculum/free_fraction",
                "metrics/position_error_mm")


def curves_png(path: str | Path, runs: Mapping[str, Sequence[dict]], keys: Sequence[str] = DEFAULT_KEYS, *,
               title: str = "", x_key: str = "it", width: int = 900, panel_h: int = 150) -> Path:
    """Draw ``keys`` of each run's rows (``curves.jsonl`` lines) against ``x_key``; one colour per run."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default()
    keys = [k for k in keys if any(k in row for rows in runs.values() for row in rows)]
    left, top, gap = 70, 30, 28
    per_row = max(1, (width - left) // 210)
    legend_rows = (len(runs) + per_row - 1) // per_row
    height = top + max(1, len(keys)) * (panel_h + gap) + 24 + 16 * legend_rows
    img = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(img)
    draw.text((left, 8), title, fill="black", font=font)
    xs_all = [row[x_key] for rows in runs.values() for row in rows if x_key in row]
    x0, x1 = (min(xs_all), max(xs_all)) if xs_all else (0, 1)
    x1 = x1 if x1 > x0 else x0 + 1
    right = width - 20
    for k, key in enumerate(keys):
        y_top = top + k * (panel_h + gap) + 14
        y_bot = y_top + panel_h
        series = {name: np.array([(row[x_key], row[key]) for row in rows if key in row and x_key in row], float)
                  for name, rows in runs.items()}
        values = np.concatenate([s[:, 1] for s in series.values() if len(s)]) if series else np.zeros(0)
        values = values[np.isfinite(values)]
        lo, hi = (float(np.percentile(values, 1)), float(np.percentile(values, 99))) if len(values) else (0.0, 1.0)
        if hi - lo < 1e-9:
            lo, hi = lo - 0.5, hi + 0.5
        draw.text((left, y_top - 13), key, fill="black", font=font)
        draw.rectangle([left, y_top, right, y_bot], outline=(200, 200, 200))
        draw.text((4, y_top), f"{hi:.3g}", fill="black", font=font)
        draw.text((4, y_bot - 10), f"{lo:.3g}", fill="black", font=font)
        for i, (name, s) in enumerate(series.items()):
            if len(s) == 0:
                continue
            px = left + (s[:, 0] - x0) / (x1 - x0) * (right - left)
            py = y_bot - (np.clip(s[:, 1], lo, hi) - lo) / (hi - lo) * (y_bot - y_top)
            pts = [(float(a), float(b)) for a, b in zip(px, py) if np.isfinite(b)]
            colour = COLOURS[i % len(COLOURS)]
            if len(pts) > 1:
                draw.line(pts, fill=colour, width=2)
            elif pts:
                draw.ellipse([pts[0][0] - 2, pts[0][1] - 2, pts[0][0] + 2, pts[0][1] + 2], fill=colour)
    y = top + len(keys) * (panel_h + gap) + 2
    draw.text((left, y), f"{x_key} {x0:g}", fill="black", font=font)
    draw.text((right - 60, y), f"{x1:g}", fill="black", font=font)
    for i, name in enumerate(runs):
        x, yy = left + (i % per_row) * 210, y + 18 + 16 * (i // per_row)
        draw.rectangle([x, yy + 2, x + 10, yy + 10], fill=COLOURS[i % len(COLOURS)])
        draw.text((x + 14, yy), name, fill="black", font=font)
    path = Path(path)
    img.save(path)
    return path

"""``t2r retarget``: human hand motion -> robot joint targets (the kinematic reference), from a demo or from arrays.

    t2r retarget grasp.mcap --hand leap --out grasp_leap.npz
    t2r retarget --keypoints KP.npy [--wrist WRIST.npy] --hand leap --out Q.npy
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from t2r_toolkit.errors import T2RError

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def _load_npy(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise T2RError(f"{path}: no such file ({what})")
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise T2RError(f"{path}: not a .npy array ({what}): {exc}") from None


class _Progress:
    """Progress on stderr for long inputs: a line at most every half second, and the last one."""

    def __init__(self, label: str, min_frames: int = 300):
        self.label, self.min_frames = label, min_frames
        self._t0 = time.monotonic()
        self._shown = 0.0

    def __call__(self, done: int, total: int) -> None:
        if total < self.min_frames:
            return
        now = time.monotonic() - self._t0
        if done < total and now - self._shown < 0.5:
            return
        self._shown = now
        print(f"{self.label}: {done}/{total} frames ({100 * done // total}%)", file=sys.stderr, flush=True)


def retarget(
    demo: Annotated[Path | None, typer.Argument(help="Demonstration (.mcap) with /human/keypoints and /human/wrist.")] = None,
    hand: Annotated[str, typer.Option("--hand", help="Registered hand name or alias, or a hand file (.toml).")] = ...,
    out: Annotated[Path, typer.Option("--out", help=".npy: the (T, dof) joint targets; .npz: q, base_pose, q_base, t, "
                                      "status, held, error_m, ms, joints.")] = ...,
    keypoints: Annotated[Path | None, typer.Option("--keypoints", help="(T, 21, 3) MANO keypoints (.npy) in the "
                                                   "operator frame, wrist at the origin.")] = None,
    wrist: Annotated[Path | None, typer.Option("--wrist", help="(T, 7) wrist poses T_world_wrist [x y z qw qx qy qz] "
                                               "(.npy): the base follows them.")] = None,
    rate: Annotated[float, typer.Option("--rate", help="Frame rate of --keypoints [Hz] (for the low-pass).")] = 30.0,
    unit: Annotated[str, typer.Option("--unit", help="Unit of --keypoints and --wrist positions: m, cm or mm.")] = "m",
    scale: Annotated[float | None, typer.Option("--scale", help="Human-to-robot scale (default: the hand file's).")] = None,
    fixed_wrist: Annotated[bool, typer.Option("--fixed-wrist", help="Fingers only, in the base frame.")] = False,
    no_collision: Annotated[bool, typer.Option("--no-collision", help="Let fingers pass through each other.")] = False,
    no_pinch: Annotated[bool, typer.Option("--no-pinch", help="No pinch projection.")] = False,
    lowpass: Annotated[float | None, typer.Option("--lowpass", help="Low-pass cutoff [Hz]; 0: off (default: the "
                                                  "hand file's).")] = None,
    tip_offset: Annotated[str, typer.Option("--tip-offset", help="origin (the declared frames) or surface.")] = "origin",
    tips_only: Annotated[bool, typer.Option("--tips-only", help="Use only the hand file's fingertip "
                                            "correspondences.")] = False,
) -> None:
    """Retarget human hand motion to a robot hand (mink IK with collision avoidance); bad input is held or rejected."""
    from t2r_toolkit.cli.hands import get_hand_spec
    from t2r_toolkit.reference.options import RetargetOptions
    from t2r_toolkit.retarget.offline import retarget_demo, retarget_keypoints

    if (demo is None) == (keypoints is None):
        raise T2RError("give either a demo (DEMO.mcap) or --keypoints KP.npy")
    if unit not in UNITS:
        raise T2RError(f"--unit must be one of {', '.join(UNITS)}, got {unit!r}")
    if out.suffix not in (".npy", ".npz"):
        raise T2RError(f"--out {out}: expected .npy (joint targets) or .npz (every array)")
    spec = get_hand_spec(hand)
    options = RetargetOptions(scale=scale, wrist="fixed" if fixed_wrist else "free", collision=not no_collision,
                              pinch=not no_pinch, lowpass_cutoff_hz=lowpass, tip_offset=tip_offset,
                              keypoints="tips" if tips_only else "all")
    progress = _Progress("retarget")
    t0 = time.perf_counter()
    if demo is not None:
        if wrist is not None:
            raise T2RError("--wrist goes with --keypoints; a demo carries its own /human/wrist stream")
        if not demo.is_file():
            raise T2RError(f"{demo}: no such file")
        result = retarget_demo(demo, spec, options, progress=progress)
        source = demo.name
    else:
        kp = _load_npy(keypoints, "keypoints") * UNITS[unit]
        wr = None
        if wrist is not None:
            wr = _load_npy(wrist, "wrist poses").astype(float)
            if wr.ndim == 2 and wr.shape[1] == 7:
                wr[:, :3] *= UNITS[unit]
        result = retarget_keypoints(spec, kp, wrist=wr, rate_hz=rate, options=options, source=str(keypoints),
                                    fix_hint="or pass --unit mm" if unit == "m" else "", progress=progress)
        source = keypoints.name
    elapsed = time.perf_counter() - t0
    result.save(out)
    counts = result.counts()
    held = sum(v for k, v in counts.items() if k != "ok")
    n = len(result.t)
    detail = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()) if k != "ok")
    print(f"retarget: {n} frames in {elapsed:.2f} s ({np.median(result.ms):.2f} ms/frame median)"
          + (f"; {detail}" if held else ""), file=sys.stderr)
    if held:
        reasons = sorted({r for r, s in zip(result.reasons, result.status) if s != "ok" and r})
        for reason in reasons[:3]:
            print(f"  {reason}", file=sys.stderr)
    shape = "x".join(str(d) for d in result.q.shape)
    typer.echo(f"{source} -> {out} ({spec.name}, q {shape})")

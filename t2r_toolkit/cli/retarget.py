"""``t2r retarget``: human hand motion -> robot joint targets (the kinematic reference), from a demo or from arrays.

    t2r retarget grasp.mcap --hand leap --out grasp_leap.npz
    t2r retarget --keypoints KP.npy [--wrist WRIST.npy] --hand leap --out Q.npy
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from t2r_toolkit.cli.hands import ALLOW_OUTSIDE_HELP
from t2r_toolkit.errors import T2RError

if TYPE_CHECKING:
    import numpy as np

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
PROGRESS_MIN_FRAMES = 300
"""Inputs shorter than this many frames retarget in a moment: no progress bar."""


def load_array(path: Path, what: str) -> np.ndarray:
    """The real-valued array stored in the .npy file ``path``; a `T2RError` naming the file otherwise."""
    import numpy as np

    from t2r_toolkit.reference.guards import check_real

    if not path.is_file():
        raise T2RError(f"{path}: no such file ({what})")
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise T2RError(f"{path}: not a .npy array ({what}): {exc}") from None
    if isinstance(data, np.lib.npyio.NpzFile):
        names = ", ".join(data.files) or "none"
        data.close()
        raise T2RError(f"{path}: an .npz archive (arrays: {names}); {what} must be one .npy array: "
                       f"np.save('{path.stem}.npy', archive[NAME])")
    return check_real(data, source=f"{path} ({what})")


def check_out(out: Path) -> None:
    """Refuse an ``--out`` that cannot be written before any work is done."""
    if out.suffix not in (".npy", ".npz"):
        raise T2RError(f"--out {out}: expected .npy (joint targets) or .npz (every array)")
    folder = out.parent
    if not folder.is_dir():
        raise T2RError(f"--out {out}: the folder {folder} does not exist (create it first)")
    if not os.access(folder, os.W_OK):
        raise T2RError(f"--out {out}: the folder {folder} is not writable")
    if out.is_dir():
        raise T2RError(f"--out {out}: is a folder; give a file name ending in .npy or .npz")


def retarget(
    demo: Annotated[Path | None, typer.Argument(help="Demonstration (.mcap) with /human/keypoints and /human/wrist.")] = None,
    hand: Annotated[str, typer.Option("--hand", help="Registered hand name or alias, or a hand file (.toml).")] = ...,
    allow_outside: Annotated[bool, typer.Option("--allow-outside", help=ALLOW_OUTSIDE_HELP)] = False,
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
    retargeter: Annotated[str | None, typer.Option(
        "--retargeter", help="Run a registered retargeter on DEMO instead (kinematic:contact, teacher:RUN, a "
                             "plugin's), as t2r eval does; the IK options above are the kinematic reference's "
                             "own.")] = None,
) -> None:
    """Retarget human hand motion to a robot hand (mink IK with collision avoidance); bad input is held or rejected."""
    import numpy as np

    from t2r_toolkit.cli.hands import get_hand_spec
    from t2r_toolkit.cli.progress import Progress
    from t2r_toolkit.reference.options import RetargetOptions
    from t2r_toolkit.retarget.offline import retarget_demo, retarget_keypoints

    if (demo is None) == (keypoints is None):
        raise T2RError("give either a demo (DEMO.mcap) or --keypoints KP.npy")
    if unit not in UNITS:
        raise T2RError(f"--unit must be one of {', '.join(UNITS)}, got {unit!r}")
    check_out(out)
    spec = get_hand_spec(hand, allow_outside=allow_outside)
    if retargeter is not None:
        ik_options = (scale is not None, fixed_wrist, no_collision, no_pinch, lowpass is not None,
                      tip_offset != "origin", tips_only)
        if demo is None or any(ik_options):
            raise T2RError("--retargeter runs a registered retargeter on a DEMO as registered; the IK options "
                           "(--scale, --fixed-wrist, ...) and --keypoints are for the kinematic reference alone")
        if not demo.is_file():
            raise T2RError(f"{demo}: no such file")
        _registered(demo, spec, retargeter, out, rate)
        return
    options = RetargetOptions(scale=scale, wrist="fixed" if fixed_wrist else "free", collision=not no_collision,
                              pinch=not no_pinch, lowpass_cutoff_hz=lowpass, tip_offset=tip_offset,
                              keypoints="tips" if tips_only else "all")
    if demo is not None:
        if wrist is not None:
            raise T2RError("--wrist goes with --keypoints; a demo carries its own /human/wrist stream")
        if not demo.is_file():
            raise T2RError(f"{demo}: no such file")
        source = demo.name
    else:
        kp = load_array(keypoints, "keypoints") * UNITS[unit]
        wr = None
        if wrist is not None:
            wr = load_array(wrist, "wrist poses")
            if wr.ndim == 2 and wr.shape[1] == 7:
                wr[:, :3] *= UNITS[unit]
        source = keypoints.name
    t0 = time.perf_counter()
    with Progress(f"retarget {source}", unit="frames", min_total=PROGRESS_MIN_FRAMES) as progress:
        if demo is not None:
            result = retarget_demo(demo, spec, options, progress=progress.update)
        else:
            result = retarget_keypoints(spec, kp, wrist=wr, rate_hz=rate, options=options, source=str(keypoints),
                                        fix_hint="or pass --unit mm" if unit == "m" else "",
                                        progress=progress.update)
    elapsed = time.perf_counter() - t0
    result.save(out)
    counts = result.counts()
    held = sum(v for k, v in counts.items() if k != "ok")
    n = len(result.t)
    detail = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()) if k != "ok")
    typer.echo(f"retarget: {n} frames in {elapsed:.2f} s ({np.median(result.ms):.2f} ms/frame median)"
               + (f"; {detail}" if held else ""), err=True)
    if held:
        reasons = sorted({r for r, s in zip(result.reasons, result.status) if s != "ok" and r})
        for reason in reasons[:3]:
            typer.echo(f"  {reason}", err=True)
    shape = "x".join(str(d) for d in result.q.shape)
    typer.echo(f"{source} -> {out} ({spec.name}, q {shape})")


def _registered(demo: Path, spec, name: str, out: Path, rate: float) -> None:
    """``t2r retarget DEMO --retargeter NAME``: the registered retargeter over the prepared demonstration."""
    import numpy as np

    from t2r_toolkit.cli.progress import Progress
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.retarget.offline import run_retargeter
    from t2r_toolkit.retarget.registry import build_retargeter, retargeter_needs
    from t2r_toolkit.sim.objects import scene_builder, task_object_geometry

    prepared = prepare(demo, rate, touch=retargeter_needs(name).human_touch, purpose=f"for {name}")
    geometry = None
    if retargeter_needs(name).object_geometry:
        geometry = task_object_geometry(scene_builder(prepared.meta), prepared.meta.object or "object")
    t0 = time.perf_counter()
    with Progress(f"retarget {demo.name}", unit="frames", min_total=PROGRESS_MIN_FRAMES) as progress:
        result = run_retargeter(build_retargeter(name, spec, geometry=geometry), prepared, progress=progress.update)
    result.save(out)
    typer.echo(f"retarget: {len(result.t)} frames in {time.perf_counter() - t0:.2f} s "
               f"({np.median(result.ms):.2f} ms/frame median)", err=True)
    typer.echo(f"{demo.name} -> {out} ({spec.name}, {name}, q {'x'.join(str(d) for d in result.q.shape)})")

"""`t2r eval`: retarget a demonstration, reconstruct the robot's contacts, score them as the paper does.

Per demonstration (all streams resampled onto one clock at ``rate_hz``):

1. retarget the human hand motion with any registered retargeter (`t2r_toolkit.retarget.registry`):
   ``kinematic:contact`` (the default; object-aware), ``kinematic`` (the hand motion alone), a teacher
   (``teacher:RUN``), a plugin's; it gets what its `Needs` ask for (object pose and geometry, the human's touch, history);
2. rebuild the demonstration's task scene (``task``, ``object``, ``seed`` in its metadata) and reconstruct the
   robot contacts ``c_R`` (tracked: the object on its tracked pose; free: the object by physics);
3. *preference alignment*: ``c_R`` against the human's binarised touch aligned to the hand's regions;
   *tactile fidelity*: ``c_R`` against a real robot's measured touch, when the recording has TwinTac/FSR
   streams; object-motion error and task completion in free mode.

Aggregates pool counts and onset pairs over demonstrations (the paper's definition), never average rates.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from t2r_toolkit.demo.model import Demo
from t2r_toolkit.demo.prepare import PreparedDemo, prepare, zero_order_hold
from t2r_toolkit.errors import T2RError
from t2r_toolkit.eval.metrics import ContactEvaluation, aggregate, evaluate_contacts, object_motion_error
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.retarget import DEFAULT as DEFAULT_RETARGETER
from t2r_toolkit.retarget.contract import RetargetResult
from t2r_toolkit.retarget.offline import run_retargeter
from t2r_toolkit.retarget.registry import build_retargeter, retargeter_needs
from t2r_toolkit.sensors.robot_tactile import robot_contacts
from t2r_toolkit.sim.objects import scene_builder, task_object_geometry
from t2r_toolkit.sim.reconstruct import CONTACT_THRESHOLD_N, Mode, Reconstruction, Reconstructor

DEFAULT_RATE_HZ = 30.0
"""The tracker's rate: object poses arrive at 30 Hz, so contacts are compared at 30 Hz."""


@dataclass(frozen=True)
class DemoEvaluation:
    """Everything measured on one demonstration."""

    name: str
    hand: str
    mode: str
    preference: ContactEvaluation
    fidelity: ContactEvaluation | None
    """The reconstructed contacts against the real robot's measured touch (a replay on the robot), or None."""
    real_vs_human: ContactEvaluation | None
    """The real robot's measured touch against the human's (how well the replay kept the human's contacts)."""
    completion: float | None
    failure: str | None
    success: bool | None
    """The task's own success (completion at its success level, no failure); None in tracked mode."""
    object_error: dict | None
    retarget_ms: float
    """Median retargeting time per frame [ms]."""
    reconstruct_ms: float
    """Median reconstruction time per frame [ms] (in a batch: a batch frame's wall time over its worlds)."""
    frames: int
    t_start: float
    """[s] the demo-clock time of the first evaluated frame (``t`` counts from it)."""
    # timelines for plots: (T,) time and (T, K) contacts
    t: np.ndarray = field(repr=False)
    robot: np.ndarray = field(repr=False)
    human: np.ndarray = field(repr=False)
    real: np.ndarray | None = field(repr=False, default=None)
    regions: tuple[str, ...] = ()


ROBOT_CALIBRATION_S = 1.0
"""[s] the start of a replay, before the hand touches anything, calibrates the TwinTac thresholds."""


def _real_contacts(demo: Demo, spec: HandSpec, t: np.ndarray) -> np.ndarray | None:
    """Real-robot contacts (T, K) on the clock ``t`` from the raw TwinTac/FSR streams, or None.

    TwinTac thresholds come from the stream's own unloaded start (`ROBOT_CALIBRATION_S`; baseline = its first
    50 frames, as the TwinTac reader does); FSRs use a zero threshold. A stream's ``source`` URI tells which
    sensor it is. Streams are held onto ``t``.
    """
    from t2r_toolkit.sensors.robot_tactile import calibrate_robot_thresholds

    found = {}
    for topic, stream in demo.streams.items():
        scheme = stream.meta.get("source", "").partition(":")[0]
        if topic.startswith("/robot/tactile") and len(stream) and scheme in ("twintac", "fsr"):
            found[scheme] = stream
    if not found:
        return None
    thresholds = None
    if "twintac" in found:
        tw = found["twintac"]
        quiet = tw.data[tw.t - tw.t.min() <= ROBOT_CALIBRATION_S].astype(float)
        thresholds = calibrate_robot_thresholds(quiet)
    held = {scheme: zero_order_hold(s.t, s.data.astype(float), t) for scheme, s in found.items()}
    try:
        return robot_contacts(spec, held.get("twintac"), held.get("fsr"), thresholds)
    except ValueError as exc:  # a region whose sensor was not recorded, or a stream with too few channels
        raise T2RError(f"{demo.path or 'demo'}: the real robot's touch: {exc}") from None


@dataclass(frozen=True)
class Retargeted:
    """A demonstration ready to reconstruct: its prepared frames, its task scene's builder, the robot targets."""

    demo: PreparedDemo
    build: Callable
    ref: RetargetResult


def retarget_for_eval(path: str | Path | Demo, spec: HandSpec, *, retargeter: str = DEFAULT_RETARGETER,
                      mode: Mode = "tracked", rate_hz: float = DEFAULT_RATE_HZ,
                      progress: Callable[[int, int], None] | None = None) -> Retargeted:
    """Steps 1 and 2 of the module docstring: prepare, rebuild the scene, retarget."""
    needs = retargeter_needs(retargeter)
    if needs.future and mode != "free":
        raise T2RError(f"{retargeter}: a retargeter that needs the whole demonstration (a teacher) is evaluated in "
                       "free dynamics (the paper's protocol): pass --mode free")
    demo = prepare(path, rate_hz, touch=False, purpose="to evaluate")
    build = scene_builder(demo.meta)
    geometry = task_object_geometry(build, demo.meta.object or "object") if needs.object_geometry else None
    ref = run_retargeter(build_retargeter(retargeter, spec, geometry=geometry), demo, progress=progress)
    return Retargeted(demo, build, ref)


def score_demo(item: Retargeted, out: Reconstruction, spec: HandSpec, mode: Mode) -> DemoEvaluation:
    """Step 3: the reconstruction ``out`` of ``item`` scored against the human's (and the real robot's) touch."""
    demo, ref = item.demo, item.ref
    t, poses = demo.t, demo.object_pose
    human = demo.touch_on(spec)
    preference = evaluate_contacts(out.contact, human, t)
    real = _real_contacts(demo.raw, spec, t)
    fidelity = None if real is None else evaluate_contacts(out.contact, real, t)
    real_vs_human = None if real is None else evaluate_contacts(real, human, t)
    tracked = mode == "tracked"
    return DemoEvaluation(name=demo.name, hand=spec.name, mode=mode, preference=preference, fidelity=fidelity,
                          real_vs_human=real_vs_human,
                          completion=None if tracked else out.completion, failure=out.failure,
                          success=None if tracked else out.success,
                          object_error=None if tracked else object_motion_error(out.object_pose, poses),
                          retarget_ms=float(np.median(ref.ms)), reconstruct_ms=float(np.median(out.compute_ms)),
                          frames=len(t), t_start=float(t[0]), t=t - t[0], robot=out.contact, human=human, real=real,
                          regions=out.regions)


def evaluate_demo(path: str | Path | Demo, spec: HandSpec, *, retargeter: str = DEFAULT_RETARGETER,
                  mode: Mode = "tracked",
                  rate_hz: float = DEFAULT_RATE_HZ, threshold: float = CONTACT_THRESHOLD_N,
                  progress: Callable[[int, int], None] | None = None) -> DemoEvaluation:
    """Evaluate one demonstration on one hand with the registered retargeter ``retargeter``."""
    item = retarget_for_eval(path, spec, retargeter=retargeter, mode=mode, rate_hz=rate_hz, progress=progress)
    t = item.demo.t
    # the task metric means nothing while the object follows its tracked pose: track it only in free mode
    rec = Reconstructor(spec, item.build, mode=mode, threshold=threshold, track_task=mode != "tracked")
    return score_demo(item, rec.run(t - t[0], item.ref.q, item.ref.q_base, item.demo.object_pose), spec, mode)


DEFAULT_BATCH = 1
"""Demonstrations reconstructed together by `evaluate_demos` by default: one after another, measured the fastest on
a shared 2-core machine (a batch pays only with idle cores for its threads; docs/scale.md)."""


def evaluate_demos(paths: Sequence[str | Path | Demo], spec: HandSpec, *, batch: int = DEFAULT_BATCH,
                   threads: int = 0, retargeter: str = DEFAULT_RETARGETER, mode: Mode = "tracked",
                   rate_hz: float = DEFAULT_RATE_HZ, threshold: float = CONTACT_THRESHOLD_N,
                   progress: Callable[[int], Callable[[int, int], None] | None] | None = None
                   ) -> list[DemoEvaluation]:
    """`evaluate_demo` of every demonstration of ``paths``, ``batch`` at a time: each retargeted in turn, then
    their physics stepped together on ``threads`` threads (0: every core) in one `BatchReconstructor`; the same
    evaluations as `evaluate_demo` one after another (``batch`` 1 is that), bar the timings. ``progress(i)``: the
    retargeting progress callback of demonstration ``i``, asked for as it starts."""
    from t2r_toolkit.sim.batch import BatchReconstructor, check_threads

    check_threads(threads)
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise T2RError(f"batch {batch!r}: expected an integer >= 1 (demonstrations reconstructed together)")
    results: list[DemoEvaluation] = []
    for first in range(0, len(paths), batch):
        chunk = range(first, min(first + batch, len(paths)))
        if len(chunk) == 1:
            i = chunk[0]
            results.append(evaluate_demo(paths[i], spec, retargeter=retargeter, mode=mode, rate_hz=rate_hz,
                                         threshold=threshold, progress=None if progress is None else progress(i)))
            continue
        items = [retarget_for_eval(paths[i], spec, retargeter=retargeter, mode=mode, rate_hz=rate_hz,
                                   progress=None if progress is None else progress(i)) for i in chunk]
        rec = BatchReconstructor.of(spec, [item.build for item in items], modes=mode, threshold=threshold,
                                    track_task=mode != "tracked", threads=threads)
        outs = rec.run([item.demo.t - item.demo.t[0] for item in items], [item.ref.q for item in items],
                       [item.ref.q_base for item in items], [item.demo.object_pose for item in items])
        results.extend(score_demo(item, out, spec, mode) for item, out in zip(items, outs))
    return results


def summary_rows(evaluations: Sequence[DemoEvaluation]) -> list[dict]:
    """One row per demonstration plus the pooled aggregate, in the paper's units."""
    rows = []
    for e in evaluations:
        rows.append(_row(e.name, [e]))
    if len(evaluations) > 1:
        rows.append(_row("all", list(evaluations)))
    return rows


def _row(name: str, evals: Sequence[DemoEvaluation]) -> dict:
    pref = aggregate(e.preference for e in evals).row()
    fid = [e.fidelity for e in evals if e.fidelity is not None]
    real = [e.real_vs_human for e in evals if e.real_vs_human is not None]
    completion = [e.completion for e in evals if e.completion is not None]
    obj = [e.object_error["position_pct"] for e in evals if e.object_error is not None]
    return {
        "demo": name, "frames": sum(e.frames for e in evals),
        "preference": pref,
        "fidelity": aggregate(fid).row() if fid else None,
        "real_vs_human": aggregate(real).row() if real else None,
        "completion_pct": 100 * float(np.mean(completion)) if completion else None,
        "success": sum(1 for e in evals if e.success),
        "failures": [e.failure for e in evals if e.failure],
        "object_error_pct": float(np.mean(obj)) if obj else None,
        "retarget_ms": float(np.median([e.retarget_ms for e in evals])),
        "reconstruct_ms": float(np.median([e.reconstruct_ms for e in evals])),
    }

"""`t2r eval`: retarget a demonstration, reconstruct the robot's contacts, score them as the paper does.

Per demonstration (all streams resampled onto one clock at ``rate_hz``):

1. retarget the human hand motion: ``kinematic`` (the default; the hand motion alone), ``kinematic:contact``
   (object-aware: fingertips the human holds on the object are put on it) or a teacher (``teacher:RUN``);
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

from t2r_toolkit.demo.format import Demo, read_demo
from t2r_toolkit.errors import T2RError
from t2r_toolkit.eval.metrics import ContactEvaluation, aggregate, evaluate_contacts, object_motion_error
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.sensors.robot_tactile import align_to_hand, robot_contacts
from t2r_toolkit.sensors.touch import human_touch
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
    completion: float | None
    failure: str | None
    object_error: dict | None
    retarget_ms: float
    """Median retargeting time per frame [ms]."""
    reconstruct_ms: float
    """Median reconstruction time per frame [ms]."""
    frames: int
    t_start: float
    """[s] the demo-clock time of the first evaluated frame (``t`` counts from it)."""
    # timelines for plots: (T,) time and (T, K) contacts
    t: np.ndarray = field(repr=False)
    robot: np.ndarray = field(repr=False)
    human: np.ndarray = field(repr=False)
    real: np.ndarray | None = field(repr=False, default=None)
    regions: tuple[str, ...] = ()


def scene_builder(demo: Demo) -> Callable:
    from t2r_toolkit.tasks.base import get_task

    meta = demo.metadata
    missing = [k for k in ("task", "seed") if k not in meta]
    if missing:
        raise T2RError(f"{demo.path or 'demo'}: metadata lacks {', '.join(missing)}: the task scene cannot be rebuilt")
    task = get_task(str(meta["task"]))
    obj, seed, randomize = meta.get("object"), int(meta["seed"]), bool(meta.get("randomize", True))
    return lambda scene: task.build(scene, object=obj, seed=seed, randomize=randomize)


def task_object(demo: Demo):
    """The demonstration's object alone (a `mujoco.MjSpec`: its collision geoms in one body, the object frame),
    rebuilt from its task scene: what an object-aware retargeter knows of it (`RetargetOptions.contact_targets`)."""
    return scene_object(scene_builder(demo))


def scene_object(build: Callable):
    """The object of the task scene that ``build(scene)`` adds (see `scene_builder`), alone, as a `mujoco.MjSpec`."""
    import mujoco

    from t2r_toolkit.reference.surface import object_spec

    scene = mujoco.MjSpec()
    instance = build(scene)
    model = scene.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return object_spec(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, instance.object_body))


REFERENCES = {"kinematic": "hand", "kinematic:contact": "contact"}
"""`t2r eval --retargeter` names of the kinematic references: from the hand motion alone, or object-aware."""


def demo_reference(spec: HandSpec, raw: Demo, demo: Demo, valid: np.ndarray, *, reference: str = "hand",
                   progress: Callable[[int, int], None] | None = None):
    """The kinematic reference of the ``valid`` frames of ``demo`` (``raw`` resampled): ``hand`` retargets the hand
    motion alone; ``contact`` also gets the object (its pose each frame, its geometry from the task scene) and puts
    the fingertips the human holds on the object onto it (`RetargetOptions.contact_targets`)."""
    from t2r_toolkit.reference.options import OBJECT_AWARE
    from t2r_toolkit.retarget.offline import retarget_keypoints

    if reference not in REFERENCES.values():
        raise T2RError(f"reference {reference!r}: expected {' or '.join(map(repr, REFERENCES.values()))}")
    kw = {}
    if reference == "contact":
        kw = {"options": OBJECT_AWARE, "obstacle": task_object(raw),
              "object_poses": demo["/object/pose"].data[valid].astype(float)}
    return retarget_keypoints(spec, demo["/human/keypoints"].data[valid], wrist=demo["/human/wrist"].data[valid],
                              t=demo["/human/keypoints"].t[valid], source=str(raw.path or "demo"), progress=progress,
                              **kw)


def zero_order_hold(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold of ``values`` (N, ...) sampled at ``t_src`` onto ``t``; before the first sample: the first."""
    order = np.argsort(t_src, kind="stable")
    idx = np.clip(np.searchsorted(t_src[order], t, side="right") - 1, 0, len(order) - 1)
    return values[order][idx]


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
    return robot_contacts(spec, held.get("twintac"), held.get("fsr"), thresholds)


def evaluate_demo(path: str | Path | Demo, spec: HandSpec, *, retargeter: str = "kinematic", mode: Mode = "tracked",
                  rate_hz: float = DEFAULT_RATE_HZ, threshold: float = CONTACT_THRESHOLD_N,
                  progress: Callable[[int, int], None] | None = None) -> DemoEvaluation:
    """Evaluate one demonstration on one hand."""
    raw = path if isinstance(path, Demo) else read_demo(path)
    name = Path(raw.path).stem if raw.path else "demo"
    for topic in ("/human/keypoints", "/human/wrist", "/object/pose"):
        if topic not in raw or len(raw[topic]) < 2:
            raise T2RError(f"{raw.path or 'demo'}: needs the stream {topic} to evaluate")
    teacher = retargeter.partition(":")[2] if retargeter.startswith("teacher:") else None
    if teacher is not None and mode != "free":
        raise T2RError(f"{retargeter}: a teacher is evaluated in free dynamics (the paper's protocol): pass --mode free")
    if teacher is None and retargeter not in REFERENCES:
        raise T2RError(f"retargeter {retargeter!r}: expected {', '.join(map(repr, REFERENCES))} or 'teacher:RUN' "
                       "(a `t2r teach` run folder)")
    demo = raw.resample(rate_hz)
    valid = np.ones(len(demo["/human/keypoints"].t), bool)
    for topic in ("/human/keypoints", "/human/wrist", "/object/pose", "/human/taxels"):
        if topic in demo and demo[topic].valid is not None:
            valid &= demo[topic].valid
    if valid.sum() < 2:
        raise T2RError(f"{raw.path or 'demo'}: the streams do not overlap in time")
    t = demo["/human/keypoints"].t[valid]
    if teacher is None:
        ref = demo_reference(spec, raw, demo, valid, reference=REFERENCES[retargeter], progress=progress)
    else:  # the teacher's closed-loop targets on this demonstration's reference (t2r_toolkit.teacher.export)
        from t2r_toolkit.teacher.export import teacher_reference

        ref = teacher_reference(teacher, raw, spec, t=t, rate_hz=rate_hz)
    poses = demo["/object/pose"].data[valid].astype(float)
    # the task metric means nothing while the object follows its tracked pose: track it only in free mode
    rec = Reconstructor(spec, scene_builder(raw), mode=mode, threshold=threshold, track_task=mode != "tracked")
    out: Reconstruction = rec.run(t - t[0], ref.q, ref.q_base, poses)
    # binarise at the glove's own rate (its thresholds are calibrated over frames of that rate), then hold
    touch = human_touch(raw)
    human = align_to_hand(zero_order_hold(touch.t, touch.contact, t), spec)
    preference = evaluate_contacts(out.contact, human, t)
    real = _real_contacts(raw, spec, t)
    fidelity = None if real is None else evaluate_contacts(out.contact, real, t)
    object_error = object_motion_error(out.object_pose, poses) if mode != "tracked" else None
    return DemoEvaluation(name=name, hand=spec.name, mode=mode, preference=preference, fidelity=fidelity,
                          completion=out.completion if mode != "tracked" else None, failure=out.failure,
                          object_error=object_error, retarget_ms=float(np.median(ref.ms)),
                          reconstruct_ms=float(np.median(out.compute_ms)), frames=len(t), t_start=float(t[0]),
                          t=t - t[0],
                          robot=out.contact, human=human, real=real,
                          regions=out.regions)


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
    completion = [e.completion for e in evals if e.completion is not None]
    obj = [e.object_error["position_pct"] for e in evals if e.object_error is not None]
    return {
        "demo": name, "frames": sum(e.frames for e in evals),
        "preference": pref,
        "fidelity": aggregate(fid).row() if fid else None,
        "completion_pct": 100 * float(np.mean(completion)) if completion else None,
        "success": sum(1 for e in evals if e.completion is not None and e.completion >= 0.9 and e.failure is None),
        "failures": [e.failure for e in evals if e.failure],
        "object_error_pct": float(np.mean(obj)) if obj else None,
        "retarget_ms": float(np.median([e.retarget_ms for e in evals])),
        "reconstruct_ms": float(np.median([e.reconstruct_ms for e in evals])),
    }

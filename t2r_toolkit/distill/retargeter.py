"""The distilled student as a causal retargeter: ``student:RUN`` (a `t2r distill` run or its ``student.pt``) and
``student`` (the one shipped in the package for the hand).

    retargeter = build_retargeter("student", spec, geometry=task_object_geometry(build, "cube"))
    target = retargeter.push(Observation(t, hand=frame, object_pose=pose, touch=c_h))   # target.contact: c_R

Per tick: the plain kinematic reference of the hand motion (`KinematicRetargeter`, the same IK as ``kinematic``),
the tracked object in its base frame and c_H make one feature row (`t2r_toolkit.distill.features`); a ring buffer
keeps the last H rows and the network's output at the newest one is the target: the reference plus the predicted
residual, clipped to the joint limits, and c_R. **First frames:** the buffer starts filled with the first frame,
so for H - 1 frames the student sees that frame as its past (training pads windows the same way). Without a glove
(``touch`` None) c_H is masked, as in the training's tactile dropout. Before the object's first pose the student
outputs the plain reference (status ``held``-free, reason "no object pose yet").
"""

from __future__ import annotations

import io
import math
import time
import warnings
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from t2r_toolkit.distill.config import StudentConfig
from t2r_toolkit.distill.features import feature_size, frame_features, mask_touch, object_in_base
from t2r_toolkit.distill.geometry import PointNetEncoder, object_points
from t2r_toolkit.distill.model import StudentNet
from t2r_toolkit.distill.train import StudentRunError, load_student_file
from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.retarget.contract import Needs, Observation, RobotTarget

BACKENDS = ("torch", "torchscript", "onnx")
DEFAULT_BACKEND = "onnx"
"""Measured on this project's 2-core CPU at batch 1 (benchmarks/bench_student.py, docs/distillation.md)."""


def shipped_student(spec: HandSpec) -> Path | None:
    """The student shipped in the package for ``spec`` (``t2r_toolkit/distill/shipped/<hand>.pt``), or None."""
    path = Path(str(resources.files("t2r_toolkit.distill") / "shipped" / f"{spec.name}.pt"))
    return path if path.is_file() else None


class _Onnx:
    """The network exported to ONNX and run by ONNX Runtime on one thread (batch 1, H frames)."""

    def __init__(self, net: StudentNet, features: int, geometry_dim: int):
        import onnxruntime as ort

        buf = io.BytesIO()
        x, g = torch.zeros(1, net.history, features), torch.zeros(1, geometry_dim)
        with warnings.catch_warnings():  # the tracer's notes on shape checks it folds into constants
            warnings.simplefilter("ignore")
            torch.onnx.export(net, (x, g), buf, input_names=["x", "g"], output_names=["residual", "contact"],
                              dynamo=False)
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(buf.getvalue(), options, providers=["CPUExecutionProvider"])

    def __call__(self, x: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        residual, contact = self.session.run(None, {"x": x, "g": g})
        return residual, contact


class _Torch:
    def __init__(self, net: StudentNet, features: int, geometry_dim: int, *, script: bool):
        self.net = net
        if script:
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # trace/freeze deprecation notes; the graph is checked in tests
                self.net = torch.jit.freeze(torch.jit.trace(net, (torch.zeros(1, net.history, features),
                                                                  torch.zeros(1, geometry_dim))))

    def __call__(self, x: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with torch.inference_mode():
            residual, contact = self.net(torch.from_numpy(x), torch.from_numpy(g))
        return residual.numpy(), contact.numpy()


class StudentRetargeter:
    needs = Needs(object_pose=True, object_geometry=True, human_touch=True)

    def __init__(self, spec: HandSpec, saved: dict, geometry, *, source: str, backend: str = DEFAULT_BACKEND):
        from t2r_toolkit.hands.model import build_hand
        from t2r_toolkit.retarget.kinematic import KinematicRetargeter

        if saved["hand"] not in (spec.name, *spec.aliases):
            raise StudentRunError(f"student {source} drives hand {saved['hand']!r}, not {spec.name!r}")
        if list(saved["joints"]) != list(spec.joints) or list(saved["regions"]) != list(spec.region_names):
            raise StudentRunError(f"student {source}: its joints or regions differ from hand {spec.name!r}'s "
                                  "(the hand file changed since it was trained)")
        if backend not in BACKENDS:
            raise T2RError(f"student backend {backend!r}: expected one of {', '.join(BACKENDS)}")
        self.spec, self.source, self.backend = spec, source, backend
        self.config = cfg = StudentConfig.model_validate(saved["settings"])
        self.rate_hz = float(saved["rate_hz"])
        self.K, self.dof = len(spec.region_names), spec.dof
        F = feature_size(self.dof, self.K)
        if saved["features"] != F:
            raise StudentRunError(f"student {source}: {saved['features']} input features, hand {spec.name!r} "
                                  f"makes {F}")
        net = StudentNet(F, self.dof + 6, self.K, cfg.model)
        net.load_state_dict(saved["net"])
        net.eval()
        encoder = PointNetEncoder(cfg.model.geometry_dim)
        encoder.load_state_dict(saved["encoder"])
        encoder.eval()
        points = object_points(geometry, cfg.data.points)
        with torch.no_grad():
            g = encoder(torch.from_numpy(points)[None]).numpy()
        self.g = (g if cfg.model.geometry else np.zeros_like(g)).astype(np.float32)
        self.run = _Onnx(net, F, cfg.model.geometry_dim) if backend == "onnx" else \
            _Torch(net, F, cfg.model.geometry_dim, script=backend == "torchscript")
        self.contact_head = cfg.model.contact_head
        self.kinematic = KinematicRetargeter(spec)
        hand = build_hand(spec)
        self.lower, self.upper = hand.lower, hand.upper
        self.H = cfg.model.history
        self.reset()

    @classmethod
    def load(cls, spec: HandSpec, argument: str | None, geometry, *, backend: str = DEFAULT_BACKEND
             ) -> StudentRetargeter:
        """``argument``: a run folder or a ``student.pt``; None: the shipped student of ``spec``."""
        if argument is None:
            path = shipped_student(spec)
            if path is None:
                raise StudentRunError(f"no student ships for hand {spec.name!r}: train one with `t2r distill` and "
                                      "use student:RUN, or use kinematic:contact")
        else:
            path = Path(argument)
        return cls(spec, load_student_file(path), geometry, source=str(path), backend=backend)

    def reset(self) -> None:
        self.kinematic.reset()
        self._buffer: np.ndarray | None = None
        self._pose: np.ndarray | None = None

    def push(self, obs: Observation) -> RobotTarget:
        t0 = time.perf_counter()
        plain = self.kinematic.push(replace(obs, object_pose=None, touch=None, history=()))
        if plain.q_base is None:
            raise T2RError(f"the student drives a free wrist: hand {self.spec.name!r} got no base targets")
        pose = obs.object_pose
        if pose is not None and np.all(np.isfinite(pose)):
            self._pose = np.asarray(pose, float)
        if self._pose is None:  # nothing to condition on yet: the plain reference
            return replace(plain, reason=plain.reason or "no object pose yet",
                           timing={**plain.timing, "total_ms": 1e3 * (time.perf_counter() - t0)})
        ref = np.concatenate([plain.q, plain.q_base])
        touch = obs.touch
        row = frame_features(ref, object_in_base(plain.base_pose, self._pose),
                             np.zeros(self.K) if touch is None else np.asarray(touch, float))
        if touch is None:
            row = mask_touch(row, self.K)
        if self._buffer is None:
            self._buffer = np.repeat(row[None], self.H, axis=0)
        else:
            self._buffer = np.roll(self._buffer, -1, axis=0)
            self._buffer[-1] = row
        t1 = time.perf_counter()
        residual, logits = self.run(self._buffer[None], self.g)
        net_ms = 1e3 * (time.perf_counter() - t1)
        out = ref + residual[0, -1]
        q = np.clip(out[:self.dof], self.lower, self.upper)
        q_base = out[self.dof:]
        contact = 1.0 / (1.0 + np.exp(-logits[0, -1])) if self.contact_head else None
        base_pose = self.kinematic.reference.base_pose_of(q_base)
        return RobotTarget(t=plain.t, q=q, base_pose=base_pose, q_base=q_base,
                           timing={"total_ms": 1e3 * (time.perf_counter() - t0), "ik_ms": plain.timing.get("ik_ms", 0.0),
                                   "net_ms": net_ms, "iterations": plain.timing.get("iterations", 0)},
                           status=plain.status, reason=plain.reason, flags=plain.flags, error_m=math.nan,
                           contact=contact)


def build_student(spec: HandSpec, *, argument: str | None = None, geometry=None) -> StudentRetargeter:
    """``student`` / ``student:RUN`` (the registry's builder)."""
    if geometry is None:
        raise T2RError("the student needs the object's geometry (the task's object)")
    return StudentRetargeter.load(spec, argument, geometry)

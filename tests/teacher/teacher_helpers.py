"""Small teacher inputs built in the tests (no synthesizer): arrays for `TeacherData`, and a short human demo file."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.sim.scene import new_scene
from t2r_toolkit.tasks import get_task
from t2r_toolkit.teacher.data import DemoReference, TeacherData

FAR = (0.3, 0.3, 0.3, 0.0, 0.0, 0.0)
"""A floating-base pose that keeps the hand clear of the table and the object."""


def leap():
    return get_plugins().hands.get("leap")


def rest_pose(seed: int = 0, randomize: bool = False) -> np.ndarray:
    """(7,) where the pick task puts the cube for ``seed``."""
    inst = get_task("pick").build(new_scene(), object="cube", seed=seed, randomize=randomize)
    return np.array(inst.object.pose_world)


def reference(name: str = "ref", T: int = 20, *, q_base=FAR, object_pose=None, human=None, seed: int = 0,
              randomize: bool = False) -> DemoReference:
    """A pick/cube reference of T frames at 30 Hz; the hand still at ``q_base`` unless a (T, 6) array is given."""
    q_base = np.tile(q_base, (T, 1)) if np.ndim(q_base) == 1 else np.asarray(q_base, float)
    pose = np.tile(rest_pose(seed, randomize), (T, 1)) if object_pose is None else np.asarray(object_pose, float)
    human = np.zeros((T, 8), bool) if human is None else np.asarray(human, bool)
    return DemoReference(name, np.arange(T) / 30.0, np.zeros((T, 16)), q_base, pose, human, seed=seed,
                         randomize=randomize)


def data(*demos: DemoReference) -> TeacherData:
    return TeacherData("leap_right", "pick", "cube", tuple(leap().region_names), 30.0, tuple(demos or (reference(),)))


def push_reference(T: int = 30) -> DemoReference:
    """The open hand slides along +x at the cube's height: its palm pads meet the cube and push it."""
    x = np.linspace(-0.10, -0.02, T)
    q_base = np.stack([x, np.full(T, -0.1), np.full(T, 0.02), np.zeros(T), np.zeros(T), np.zeros(T)], axis=1)
    return reference("push", T, q_base=q_base)


def write_human_demo(path: Path, *, seconds: float = 1.5, rate: float = 30.0, object: str = "cube",
                     side: str = "right", seed: int = 0) -> Path:
    """A short pick demonstration file: a simulated human hand closing above the cube, the glove touching with the
    thumb and index from half-way, the object lifting at the end (a small version of tests/test_collect.py's)."""
    from t2r_toolkit.demo.format import DemoWriter
    from t2r_toolkit.geometry import quat_from_matrix
    from t2r_toolkit.synth.human import GRASPS, build_human_hand
    from t2r_toolkit.types import HandMotionFrame, ObjectPoseFrame, TaxelFrame

    inst = get_task("pick").build(new_scene(), object=object, seed=seed)
    layout = get_plugins()["tactile_layouts"].get("juqiao_right")
    model, hand = build_human_hand()
    hdata = mujoco.MjData(model)
    style = GRASPS["power"]
    R = np.column_stack([[0, 0, -1], [0, 1, 0], [1, 0, 0]]).astype(float)  # palm down, fingers along +x
    wxyz = quat_from_matrix(R)
    obj0 = np.asarray(inst.object.pose_world)
    meta = {"task": "pick", "object": object, "seed": seed, "randomize": True, "layout": "juqiao_right",
            "tactile_thresholds": {"groups": {"fingertip": 8.0, "palm": 8.0}, "baseline": [2.0] * 256}}
    with DemoWriter(path, metadata=meta) as out:
        t0 = 1000.0
        for k in range(int(seconds * rate)):
            t = k / rate
            close = float(np.clip(t / (0.5 * seconds), 0, 1))
            lift = float(np.clip((t - 0.6 * seconds) / (0.4 * seconds), 0, 1))
            q = (1 - close) * np.asarray(style.preshape) + close * np.asarray(style.closed)
            hand.set_q(hdata, hand.coupled(q))
            mujoco.mj_kinematics(model, hdata)
            wrist = np.concatenate([obj0[:3] + [-0.09, 0.0, 0.05 + 0.05 * lift], wxyz])
            out.write_frame(HandMotionFrame(t_device=math.nan, t_host=t0 + t, wrist=wrist,
                                            keypoints=hand.keypoints_operator(hdata), side=side))
            taxels = np.full(256, 2, np.uint8)
            if t >= 0.5 * seconds:
                for region in ("T1", "T2"):
                    taxels[layout.slot_index[region]] = 120
            out.write_frame(TaxelFrame(t_device=math.nan, t_host=t0 + t + 0.001, taxels=taxels))
            pose = obj0.copy()
            pose[2] += 0.05 * lift
            out.write_frame(ObjectPoseFrame(t_device=math.nan, t_host=t0 + t + 0.002, pose=pose))
    return path

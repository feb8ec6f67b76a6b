"""One demonstration as a robot episode: retargeted, simulated and (optionally) rendered, frame by frame.

    prepared = prepare("pick_cube_pinch_1.mcap", 30.0, touch=False)
    cameras = episode_cameras(prepared.meta, scene_builder(prepared.meta), width=320)
    episode = robot_episode(prepared, spec, retargeter="kinematic:contact", cameras=cameras,
                            on_images=lambda k, images: ...)
    episode.columns["observation.state"]       # (T, dof + 7) float32, the features of `features.robot_features`

The chain is the toolkit's stages, in order: `prepare` puts the recording on the control clock; a retargeter from
the registry (any, by name) turns the human motion into joint and base-pose targets; `Reconstructor` drives the
hand in the recording's task scene with them and reads each region's force; `FrameRenderer` draws that scene.

Frame ``k`` is causal, as a robot would log it: ``observation.*`` (and the rendered frames) are the simulated
state at ``t_k``; ``action`` is the target sent at ``t_k``, which the simulation then follows until ``t_{k+1}``.

Object (``mode``): ``tracked`` (the default) holds the object on its tracked pose, so the episode keeps the motion
the human demonstrated and the tactile streams say where the robot hand would touch that motion (the paper's
contact reconstruction); ``free`` leaves the object to physics, what an open-loop replay on a robot would do: with a
kinematic retargeter the object often slips from a grasp the human held, and the episode no longer shows the task.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from t2r_toolkit.demo.metadata import DemoMetadata
from t2r_toolkit.demo.prepare import PreparedDemo
from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import continuous_quats
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.retarget.contract import Progress
from t2r_toolkit.retarget.offline import run_retargeter
from t2r_toolkit.retarget.registry import build_retargeter, retargeter_needs
from t2r_toolkit.sensors.pose import load_transform
from t2r_toolkit.sim.handsim import ROBOT_PREFIX
from t2r_toolkit.sim.objects import scene_builder, task_object_geometry
from t2r_toolkit.sim.reconstruct import CONTACT_THRESHOLD_N, Mode, Reconstructor
from t2r_toolkit.tasks.base import get_task
from t2r_toolkit.tasks.camera import Camera

log = logging.getLogger(__name__)

INTRINSICS_KEY = "camera_intrinsics"
"""Demonstration metadata: ``{"width", "height", "fx", "fy", "cx", "cy"}`` [px] of the recording's camera, whose
pose is ``T_world_cam`` (OpenCV axes; a 4x4, a 7-vector or a file, as the pose drivers take it); with both, robot
frames are rendered from that camera (named ``camera``)."""


class ExportError(T2RError):
    """A demonstration that cannot be exported as asked."""


@dataclass(frozen=True)
class RobotEpisode:
    """A demonstration on the robot: T frames on the control clock."""

    source: str
    """The demonstration file."""
    task: str
    """The task's instruction (``Task.instruction``): the episode's task text."""
    fps: int
    columns: dict[str, np.ndarray] = field(repr=False)
    """Feature key -> (T, n) array: every non-video feature of `robot_features` (float32, bool for touch)."""
    cameras: tuple[Camera, ...] = ()
    """The cameras its frames were rendered from (empty: not rendered)."""
    completion: float | None = None
    """The task's completion in free mode (None in tracked mode, where the object follows its tracked pose)."""

    @property
    def frames(self) -> int:
        return len(self.columns["action"])

    @property
    def duration_s(self) -> float:
        return self.frames / self.fps


def recording_camera(meta: DemoMetadata, recorded: dict | None = None) -> Camera | None:
    """The recording's own camera, or None: its pose ``T_world_cam`` from the metadata, its intrinsics from the
    metadata's `INTRINSICS_KEY` or else from the calibration of the one camera it recorded (``recorded``:
    `t2r_toolkit.demo.images.camera_images`); named after that camera (``camera`` without one)."""
    raw = meta.extra.get(INTRINSICS_KEY)
    pose = meta.extra.get("T_world_cam")
    single = next(iter(recorded.values())) if recorded and len(recorded) == 1 else None
    if raw is None and single is not None and single.intrinsics is not None:
        fx, fy, cx, cy = single.intrinsics
        raw = {"width": single.width, "height": single.height, "fx": fx, "fy": fy, "cx": cx, "cy": cy}
    if raw is None or pose is None:
        return None
    try:
        T = load_transform(pose, "T_world_cam")
        width, height = int(raw["width"]), int(raw["height"])
        return Camera(single.name if single is not None else "camera", T, width, height, float(raw["fx"]),
                      float(raw["fy"]), float(raw["cx"]), float(raw["cy"]))
    except (KeyError, TypeError, ValueError, T2RError) as exc:
        raise ExportError(f"{meta.source}: metadata {INTRINSICS_KEY} / T_world_cam: expected "
                          "{width, height, fx, fy, cx, cy} [px] and a (4, 4) or (7,) pose: " + str(exc)) from None


def episode_cameras(meta: DemoMetadata, build: Callable, width: int, recorded: dict | None = None
                    ) -> tuple[Camera, ...]:
    """The camera robot frames of a demonstration are rendered from, at ``width`` px: the recording's
    (`recording_camera`), else the task's first (`Task.cameras`)."""
    cam = recording_camera(meta, recorded)
    if cam is None:
        instance = build(mujoco.MjSpec())
        cam = get_task(meta.task).cameras(instance)[0]
    return (cam.resized(width),)


def _state(rec: Reconstructor, forces: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The simulated robot (dof + 7), its region forces (K,) [N] (``forces``: those `Reconstructor.step` just
    read) and the object pose (7,) now."""
    d, body = rec.data, rec.hand.base_body_id
    state = np.concatenate([rec.hand.get_q(d), d.xpos[body], d.xquat[body]])
    if forces is None:
        forces = rec.scene.region_forces(d.sensordata[None])[0]
    return state, forces, rec.scene.object_pose(d.qpos[None])[0]


def robot_episode(prepared: PreparedDemo, spec: HandSpec, *, retargeter: str = "kinematic:contact",
                  mode: Mode = "tracked", threshold: float = CONTACT_THRESHOLD_N, cameras: Sequence[Camera] = (),
                  on_images: Callable[[int, dict[str, np.ndarray], dict[str, np.ndarray] | None], None] | None = None,
                  robot_masks: bool = False,
                  on_state: Callable[[int, Reconstructor, np.ndarray], None] | None = None,
                  progress: Progress | None = None) -> RobotEpisode:
    """Export one prepared demonstration (see the module docstring) at its rate. ``cameras``: render robot frames
    from these (`episode_cameras`; none: no frames), each passed to ``on_images(k, {camera name: (H, W, 3) uint8},
    masks)``, ``masks`` ``{camera name: (H, W) bool}`` where the robot hand is visible with ``robot_masks`` (a
    segmentation render more), else None;
    ``on_state(k, reconstructor, forces)`` sees the simulated scene of frame ``k`` and its region forces (K,) [N]
    (read only); ``progress(done, total)``
    counts the retargeted, then the simulated frames."""
    from t2r_toolkit.export.render import FrameRenderer, with_cameras

    needs = retargeter_needs(retargeter)
    meta = prepared.meta
    build = scene_builder(meta)
    task = get_task(meta.task)
    T = prepared.frames
    geometry = task_object_geometry(build, meta.object or "object") if needs.object_geometry else None
    ref = run_retargeter(build_retargeter(retargeter, spec, geometry=geometry), prepared,
                         progress=None if progress is None else (lambda k, n: progress(k, 2 * T)))
    if ref.base_pose is None or ref.q_base is None:
        raise ExportError(f"{meta.source}: retargeter {retargeter!r} gave no base targets (a fixed wrist); the "
                          "export drives a floating hand: use one with a free wrist")
    cameras = tuple(cameras)
    rec = Reconstructor(spec, with_cameras(build, cameras) if cameras else build, mode=mode, threshold=threshold,
                        track_task=mode != "tracked")
    renderer = FrameRenderer(rec.model, cameras) if cameras else None
    robot_geoms = [g for g in range(rec.model.ngeom)
                   if rec.model.body(rec.model.geom_bodyid[g]).name.startswith(ROBOT_PREFIX)]
    K = len(rec.hand.region_names)
    state, action = np.zeros((T, spec.dof + 7)), np.zeros((T, spec.dof + 7))
    tactile, env = np.zeros((T, 2 * K)), np.zeros((T, 7))
    poses = prepared.object_pose
    every = max(1, T // 100)
    try:
        rec.reset(ref.q[0], ref.q_base[0], poses[0])
        dts = np.diff(prepared.t)
        contact = None  # the last step's: its region forces are frame k's
        for k in range(T):
            state[k], forces, env[k] = _state(rec, None if contact is None else contact.forces)
            tactile[k] = np.concatenate([forces, forces >= threshold])
            action[k] = np.concatenate([ref.q[k], ref.base_pose[k]])
            if on_state is not None:
                on_state(k, rec, forces)
            if renderer is not None:
                on_images(k, renderer.render(rec.data), renderer.masks(rec.data, robot_geoms) if robot_masks else None)
            if k + 1 < T:
                contact = rec.step(ref.q[k], ref.q_base[k], float(dts[k]), poses[k + 1])
            if progress is not None and (k % every == 0 or k == T - 1):
                progress(T + k + 1, 2 * T)
    finally:
        if renderer is not None:
            renderer.close()
    for arr, col in ((state, spec.dof + 3), (action, spec.dof + 3), (env, 3)):
        arr[:, col:col + 4] = continuous_quats(arr[:, col:col + 4])
    columns = {
        "observation.state": state.astype(np.float32),
        "observation.tactile": tactile.astype(np.float32),
        "observation.environment_state": env.astype(np.float32),
        "action": action.astype(np.float32),
        "provenance.human.keypoints": prepared.keypoints.reshape(T, -1).astype(np.float32),
        "provenance.human.wrist": prepared.wrist.astype(np.float32),
        "provenance.human.object_pose": prepared.object_pose.astype(np.float32),
    }
    if prepared.human_touch is not None:
        columns["provenance.human.touch"] = np.asarray(prepared.human_touch, bool)
    completion = rec.tracker.completion() if rec.tracker is not None else None
    return RobotEpisode(source=str(meta.source), task=task.instruction(meta.object), fps=round(prepared.rate_hz),
                        columns=columns,
                        cameras=cameras, completion=completion)

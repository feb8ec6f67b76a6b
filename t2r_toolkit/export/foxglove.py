"""`t2r export foxglove`: a companion MCAP of a demonstration in Foxglove's well-known schemas.

    summary = export_foxglove("pick_1.mcap", spec, "viz/", FoxgloveOptions(retargeter="kinematic:contact"))
    summary.path                                   # viz/pick_1.foxglove.mcap

The demonstration's own channels are ``t2r.array/v1``, raw arrays no viewer decodes. The companion holds what
Foxglove's 3D, image and plot panels show, on the demonstration's clock (the export's frames, ``--fps``):

================================  ============================  ===============================================
topic                             schema                        what
================================  ============================  ===============================================
``/tf``                           ``foxglove.FrameTransforms``  ``world`` -> ``human/wrist`` (T_world_wrist),
                                                                ``human/wrist`` -> ``human/kp0..20`` (keypoints),
                                                                ``world`` -> ``object`` (tracked pose),
                                                                ``world`` -> ``robot/base`` and ``robot/object``
                                                                (simulated), ``world`` -> each camera
``/scene``                        ``foxglove.SceneUpdate``      the task scene's fixed geoms (table), once
``/robot/scene``                  ``foxglove.SceneUpdate``      the simulated robot hand's geoms, tactile pads red
                                                                in contact (`scene.SceneGeoms`), and the object
``/human/hand``                   ``foxglove.SceneUpdate``      the human keypoints and bones; a fingertip cyan
                                                                while the glove feels touch
``/robot/camera/image``           ``foxglove.CompressedImage``  the rendered robot frame (JPEG), as in
                                                                ``observation.images.*`` (not with ``video=False``)
``/robot/camera/calibration``     ``foxglove.CameraCalibration``  its intrinsics
``/camera/NAME/image``, ``...``   as recorded                   the recording's own camera images, copied
================================  ============================  ===============================================

The robot is retargeted and simulated exactly as ``t2r export lerobot`` does it (`episode.robot_episode`, the same
retargeter, mode and contact threshold), so the colours are ``observation.tactile``'s contacts. Written with the
``foxglove-sdk`` package's own MCAP writer (``pip install 't2r-toolkit[foxglove]'``).
"""

from __future__ import annotations

import io
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from t2r_toolkit.config import StrictModel
from t2r_toolkit.demo.foxglove import require_messages, stamp
from t2r_toolkit.demo.images import calibration_matrices, camera_images
from t2r_toolkit.demo.prepare import prepare
from t2r_toolkit.export.episode import ExportError, episode_cameras, robot_episode
from t2r_toolkit.export.scene import SceneGeoms
from t2r_toolkit.hands.spec import MANO_BONES, MANO_TIPS, HandSpec
from t2r_toolkit.sim.handsim import ROBOT_PREFIX
from t2r_toolkit.sim.objects import scene_builder
from t2r_toolkit.sim.reconstruct import CONTACT_THRESHOLD_N

log = logging.getLogger(__name__)

SUFFIX = ".foxglove.mcap"
SKIN = (0.92, 0.78, 0.63, 1.0)
TOUCH = (0.0, 0.9, 1.0, 1.0)


class FoxgloveOptions(StrictModel):
    """How the companion is made (the robot's part as in `t2r_toolkit.export.lerobot.ExportOptions`)."""

    retargeter: str = "kinematic:contact"
    fps: int = Field(30, ge=1, le=1000)
    mode: Literal["tracked", "free"] = "tracked"
    threshold: float = Field(CONTACT_THRESHOLD_N, ge=0.0)
    video: bool = True
    """Render the robot frames (``/robot/camera/image``)."""
    width: int = Field(320, ge=16, le=4096)
    quality: int = Field(85, ge=1, le=100)
    """JPEG quality of the rendered frames."""


@dataclass(frozen=True)
class FoxgloveSummary:
    path: Path
    frames: int
    messages: dict[str, int]
    """Messages written per topic."""
    seconds: float


def companion_path(demo: str | Path, out: str | Path) -> Path:
    """``out/<demo's stem>.foxglove.mcap``."""
    return Path(out) / (Path(demo).stem + SUFFIX)


def export_foxglove(demo: str | Path, spec: HandSpec, out: str | Path, options: FoxgloveOptions | None = None, *,
                    progress: Callable[[int, int], None] | None = None) -> FoxgloveSummary:
    """Write the companion of ``demo`` on ``spec`` into the folder ``out`` (see the module docstring); an existing
    companion is replaced."""
    import foxglove
    from foxglove import channels

    options = options or FoxgloveOptions()
    m = require_messages()
    path = Path(demo)
    if not path.is_file():
        raise ExportError(f"{path}: no such demonstration file")
    if path.name.endswith(SUFFIX):
        raise ExportError(f"{path}: a Foxglove companion, not a demonstration")
    if options.video:
        from t2r_toolkit.export.render import check_gl

        check_gl()
    start = time.perf_counter()
    prepared = prepare(path, float(options.fps), touch=False, purpose="to export")
    cameras = episode_cameras(prepared.meta, scene_builder(prepared.meta), options.width) if options.video else ()
    target = companion_path(path, out)
    target.parent.mkdir(parents=True, exist_ok=True)
    ns = np.round(prepared.t * 1e9).astype(np.int64)
    counts: dict[str, int] = {}
    context = foxglove.Context()
    tmp = target.with_name(target.name + ".partial")
    writer = foxglove.open_mcap(tmp, allow_overwrite=True, context=context)
    try:
        topics = {"/tf": channels.FrameTransformsChannel, "/scene": channels.SceneUpdateChannel,
                  "/robot/scene": channels.SceneUpdateChannel, "/human/hand": channels.SceneUpdateChannel}
        if cameras:
            topics["/robot/camera/image"] = channels.CompressedImageChannel
            topics["/robot/camera/calibration"] = channels.CameraCalibrationChannel
        recorded = camera_images(prepared.raw)
        for name in recorded:
            topics[f"/camera/{name}/image"] = channels.CompressedImageChannel
            topics[f"/camera/{name}/calibration"] = channels.CameraCalibrationChannel
        out_channels = {topic: cls(topic, context=context) for topic, cls in topics.items()}

        def log_message(topic: str, msg, t_ns: int) -> None:
            out_channels[topic].log(msg, log_time=int(t_ns))
            counts[topic] = counts.get(topic, 0) + 1

        touch = prepared.human_touch
        geoms: list[SceneGeoms] = []
        statics = [("world", cam.name, cam.T_world_cam) for cam in cameras]
        if prepared.meta.extra.get("T_world_cam") is not None and recorded:
            from t2r_toolkit.sensors.pose import load_transform

            T = load_transform(prepared.meta.extra["T_world_cam"], "T_world_cam")
            statics += [("world", name, T) for name in recorded if name not in {c.name for c in cameras}]

        def on_state(k: int, rec, forces: np.ndarray) -> None:
            ts = stamp(prepared.t[k])
            if not geoms:
                geoms.append(SceneGeoms(rec.model, spec, robot_prefix=ROBOT_PREFIX, object_body=rec.scene.object_body))
                log_message("/scene", geoms[0].static(rec.data, ts), ns[k])
            d, body = rec.data, rec.hand.base_body_id
            obj = rec.scene.object_body
            tf = [_transform(m, "world", "human/wrist", prepared.wrist[k], ts),
                  _transform(m, "world", "object", prepared.object_pose[k], ts),
                  _transform(m, "world", "robot/base", np.r_[d.xpos[body], d.xquat[body]], ts),
                  _transform(m, "world", "robot/object", np.r_[d.xpos[obj], d.xquat[obj]], ts)]
            tf += [_transform(m, "human/wrist", f"human/kp{i}", np.r_[p, 1.0, 0.0, 0.0, 0.0], ts)
                   for i, p in enumerate(prepared.keypoints[k])]
            tf += [_transform_matrix(m, parent, child, T, ts) for parent, child, T in statics]
            log_message("/tf", m.FrameTransforms(transforms=tf), ns[k])
            log_message("/robot/scene", geoms[0].update(d, forces, options.threshold, ts), ns[k])
            log_message("/human/hand", _human_hand(m, prepared.keypoints[k], None if touch is None else touch[k], ts),
                        ns[k])

        def on_images(k: int, images: dict, masks: dict | None) -> None:
            (cam,) = cameras
            ts = stamp(prepared.t[k])
            log_message("/robot/camera/image", m.CompressedImage(timestamp=ts, frame_id=cam.name,
                                                                 data=_jpeg(images[cam.name], options.quality),
                                                                 format="jpeg"), ns[k])
            log_message("/robot/camera/calibration", m.CameraCalibration(
                timestamp=ts, frame_id=cam.name, **calibration_matrices(cam.width, cam.height, cam.fx, cam.fy,
                                                                        cam.cx, cam.cy)), ns[k])

        robot_episode(prepared, spec, retargeter=options.retargeter, mode=options.mode, threshold=options.threshold,
                      cameras=cameras, on_images=on_images, on_state=on_state, progress=progress)
        t0, t1 = prepared.t[0], prepared.t[-1]
        for name, cam in recorded.items():
            calib = prepared.raw.encoded.get(f"/camera/{name}/calibration")
            for i, t in enumerate(cam.t):
                if t0 <= t <= t1:
                    msg = cam.stream.decode(i)
                    when = round(t * 1e9)
                    log_message(f"/camera/{name}/image", m.CompressedImage(
                        timestamp=stamp(t), frame_id=msg.frame_id, data=msg.data, format=msg.format), when)
                    if calib is not None and cam.intrinsics is not None:
                        fx, fy, cx, cy = cam.intrinsics
                        log_message(f"/camera/{name}/calibration", m.CameraCalibration(
                            timestamp=stamp(t), frame_id=msg.frame_id,
                            **calibration_matrices(cam.width, cam.height, fx, fy, cx, cy)), when)
        writer.write_metadata("t2r.export", {"source": path.name, "hand": spec.name, "retargeter": options.retargeter,
                                             "mode": options.mode, "fps": str(options.fps),
                                             "threshold_n": str(options.threshold)})
        writer.close()
        tmp.replace(target)
    except BaseException:
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    return FoxgloveSummary(target, prepared.frames, counts, time.perf_counter() - start)


def _transform(m, parent: str, child: str, pose: np.ndarray, ts):
    """A ``FrameTransform`` of ``pose`` (7,) [x y z qw qx qy qz]."""
    p, q = pose[:3], pose[3:7]
    return m.FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                            translation=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                            rotation=m.Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])))


def _transform_matrix(m, parent: str, child: str, T: np.ndarray, ts):
    from t2r_toolkit.geometry import quat_from_matrix

    return _transform(m, parent, child, np.r_[T[:3, 3], quat_from_matrix(T[:3, :3])], ts)


def _human_hand(m, keypoints: np.ndarray, touch: np.ndarray | None, ts):
    """The keypoints (21, 3) [m, operator frame] as spheres and bones in ``human/wrist``."""
    def colour(rgba):
        return m.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])

    touching = {tip for i, tip in enumerate(MANO_TIPS) if touch is not None and touch[i]}
    spheres = [m.SpherePrimitive(pose=m.Pose(position=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                             orientation=m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                                 size=m.Vector3(x=0.012, y=0.012, z=0.012),
                                 color=colour(TOUCH if i in touching else SKIN)) for i, p in enumerate(keypoints)]
    points = [m.Point3(x=float(keypoints[i][0]), y=float(keypoints[i][1]), z=float(keypoints[i][2]))
              for bone in MANO_BONES for i in bone]
    bones = m.LinePrimitive(type=m.LinePrimitiveLineType.LineList, thickness=0.006, points=points, color=colour(SKIN))
    return m.SceneUpdate(entities=[m.SceneEntity(timestamp=ts, frame_id="human/wrist", id="human", frame_locked=True,
                                                 spheres=spheres, lines=[bones])])


def _jpeg(rgb: np.ndarray, quality: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()

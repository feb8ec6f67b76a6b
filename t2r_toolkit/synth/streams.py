"""The simulated devices: each samples the running simulation on its own clock and adds its own noise.

- `DeviceClock`: a nominal rate with a per-recording oscillator drift and start phase; every sample gets a host
  receive time (sample time + latency + jitter, kept increasing) and, for devices that stamp their samples, a
  device time on the device's own epoch;
- `ManusSim` -> `HandMotionFrame` (wrist pose and 21 keypoints in the operator frame, noisy; no device clock);
- `GloveSim` -> `TaxelFrame` (the Juqiao glove: taxel counts with per-taxel rest offsets and flicker, and, unless
  turned off, a real glove's flaws (`t2r_toolkit.synth.human.flaws`); bend sensors, the IMU quaternion; no device
  clock);
- `TrackerSim` -> `ObjectPoseFrame` (FoundationPose: ``T_world_obj`` with per-frame jitter and a calibration
  offset, stamped by the camera);
- `CameraSim` -> `ImageFrame` (the camera's view: the scene rendered offscreen, JPEG, with its intrinsics).

Times: ``t`` is simulation time [s]; ``t_host = host_epoch + t + delay``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from t2r_toolkit.synth.config import ClockConfig, GloveNoiseConfig, HandMotionNoise, ObjectPoseNoise
from t2r_toolkit.synth.human import GloveNoise, GloveReader, HumanHand
from t2r_toolkit.synth.human.flaws import GloveFlaws
from t2r_toolkit.synth.motion import matrix_to_pose
from t2r_toolkit.tasks.camera import Camera
from t2r_toolkit.types import HandMotionFrame, ImageFrame, ObjectPoseFrame, TaxelFrame

SENSOR_TYPE = {"right": 2, "left": 1}
"""Juqiao sensor-type byte of each glove."""


class DeviceClock:
    """When a device samples (simulation time) and how its samples are stamped."""

    def __init__(self, cfg: ClockConfig, rng: np.random.Generator, host_epoch: float):
        self.cfg = cfg
        self.rng = rng
        drift = rng.uniform(-cfg.drift_ppm, cfg.drift_ppm) * 1e-6
        self.period = 1.0 / (cfg.rate_hz * (1.0 + drift))
        self.next_t = float(rng.uniform(0.0, self.period))  # devices start out of phase
        self.host_epoch = host_epoch
        self.device_epoch = float(rng.uniform(100.0, 10000.0))  # a device clock counts from its own power-up
        self._last_host = -math.inf

    def due(self, t: float) -> bool:
        return self.next_t <= t + 1e-12

    def tick(self) -> tuple[float, float, float]:
        """(sample time [s, sim], t_device [s] or NaN, t_host [s]) of the due sample; advances the clock."""
        t = self.next_t
        self.next_t += self.period
        delay = max(0.0, self.cfg.latency_s + self.rng.normal(0.0, self.cfg.jitter_s))
        t_host = max(self.host_epoch + t + delay, self._last_host + 1e-5)
        self._last_host = t_host
        t_device = self.device_epoch + t if self.cfg.device_clock else math.nan
        return t, t_device, t_host


def _small_rotation(rng: np.random.Generator, sigma_rad: float) -> np.ndarray:
    """(3, 3) a random rotation with a rotation vector ~ N(0, sigma^2) per axis."""
    v = rng.normal(0.0, sigma_rad, 3)
    q = np.zeros(4)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    mujoco.mju_axisAngle2Quat(q, v / angle, angle)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


class ManusSim:
    """MANUS hand motion of the simulated hand: the operator frame and keypoints from the hand's own sites."""

    def __init__(self, hand: HumanHand, noise: HandMotionNoise, rng: np.random.Generator):
        self.hand, self.noise, self.rng = hand, noise, rng
        self.bias = rng.uniform(-noise.wrist_bias_m, noise.wrist_bias_m, 3)

    def sample(self, data: mujoco.MjData, t_device: float, t_host: float) -> HandMotionFrame:
        n, rng = self.noise, self.rng
        kp_world = self.hand.keypoints_world(data)
        T = self.hand.operator_frame(data)
        kp = (kp_world - T[:3, 3]) @ T[:3, :3]
        kp[1:] += rng.normal(0.0, n.keypoint_sigma_m, (20, 3))
        T_noisy = T.copy()
        T_noisy[:3, 3] += self.bias + rng.normal(0.0, n.wrist_position_sigma_m, 3)
        T_noisy[:3, :3] = _small_rotation(rng, math.radians(n.wrist_rotation_sigma_deg)) @ T[:3, :3]
        return HandMotionFrame(t_device=t_device, t_host=t_host, wrist=matrix_to_pose(T_noisy), keypoints=kp,
                               side=self.hand.side)


class GloveSim:
    """The Juqiao glove worn by the simulated hand; with ``flaws`` (`GloveFlaws`) it reads like a real one."""

    def __init__(self, hand: HumanHand, cfg: GloveNoiseConfig, rng: np.random.Generator, *,
                 flaws: GloveFlaws | None = None, side_roll: np.ndarray | None = None):
        self.reader = GloveReader(hand)
        self.cfg, self.rng, self.hand = cfg, rng, hand
        self.noise = GloveNoise.sample(self.reader, rng) if cfg.noise else GloveNoise.none(self.reader)
        self.flaws = flaws
        if side_roll is not None:
            self.reader.side_roll = np.asarray(side_roll, float)
        self.sensor_type = SENSOR_TYPE[hand.side]

    def sample(self, data: mujoco.MjData, t_device: float, t_host: float) -> TaxelFrame:
        if self.flaws is None:
            taxels = self.reader.read(data, self.rng, self.noise)
        else:
            taxels = self.reader.read(data, self.rng, self.noise, flaws=self.flaws)
        R = _small_rotation(self.rng, math.radians(self.cfg.imu_sigma_deg)) @ data.xmat[self.hand.palm_body_id].reshape(3, 3)
        imu = np.zeros(4)
        mujoco.mju_mat2Quat(imu, R.reshape(9))
        return TaxelFrame(t_device=t_device, t_host=t_host, taxels=taxels, sensor_type=self.sensor_type,
                          imu_wxyz=imu)


class TrackerSim:
    """FoundationPose tracking the task's object body."""

    def __init__(self, body_id: int, noise: ObjectPoseNoise, rng: np.random.Generator, object_id: str):
        self.body_id, self.noise, self.rng, self.object_id = body_id, noise, rng, object_id
        self.bias = rng.uniform(-noise.bias_m, noise.bias_m, 3)

    def sample(self, data: mujoco.MjData, t_device: float, t_host: float) -> ObjectPoseFrame:
        b, n = self.body_id, self.noise
        T = np.eye(4)
        T[:3, :3] = _small_rotation(self.rng, math.radians(n.rotation_sigma_deg)) @ data.xmat[b].reshape(3, 3)
        T[:3, 3] = data.xpos[b] + self.bias + self.rng.normal(0.0, n.position_sigma_m, 3)
        return ObjectPoseFrame(t_device=t_device, t_host=t_host, pose=matrix_to_pose(T), object_id=self.object_id)


class CameraSim:
    """A camera filming the scene: ``model`` rendered offscreen from ``camera`` (added to the scene before it was
    compiled, `t2r_toolkit.export.render.add_cameras`), JPEG-encoded. `close` frees its OpenGL context."""

    def __init__(self, model: mujoco.MjModel, camera: Camera, quality: int = 90):
        from t2r_toolkit.export.render import FrameRenderer

        self.camera, self.quality = camera, int(quality)
        self.renderer = FrameRenderer(model, [camera])

    def sample(self, data: mujoco.MjData, t_device: float, t_host: float) -> ImageFrame:
        import io

        from PIL import Image

        rgb = self.renderer.render(data)[self.camera.name]
        buf = io.BytesIO()
        Image.fromarray(rgb).save(buf, format="JPEG", quality=self.quality)
        c = self.camera
        return ImageFrame(t_device=t_device, t_host=t_host, data=buf.getvalue(), format="jpeg", width=c.width,
                          height=c.height, camera=c.name, intrinsics=(c.fx, c.fy, c.cx, c.cy))

    def close(self) -> None:
        self.renderer.close()

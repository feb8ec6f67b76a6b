"""Configuration of the simulated demonstrator: device rates and clocks, sensor noise, retries, assistance bounds.

Everything is a frozen pydantic model with ``extra="forbid"``; `load_synth_config` reads a TOML file (any
subset of the fields) and reports a bad key as ``FILE: FIELD: message``:

    cfg = SynthConfig()                                         # the defaults below
    cfg = SynthConfig.model_validate({"tracker": {"rate_hz": 15}})
    cfg = load_synth_config("synth.toml")                      # defaults, changed by the file's fields

The defaults follow the real devices (``docs/synthetic-demonstrator.md``): MANUS hand motion at ~90 Hz with no
device clock, the Juqiao glove at 100 Hz with no device clock, FoundationPose object poses at 30 Hz stamped by
the camera. Host receive times lag the sample by a transport latency with jitter.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import Field, model_validator

from t2r_toolkit.config import StrictModel, read_toml, validate

Positive = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]


class ClockConfig(StrictModel):
    """One device's sample clock and how its samples reach the host."""

    rate_hz: Positive
    """Nominal sample rate [Hz]."""
    drift_ppm: float = 0.0
    """The device oscillator's rate error [parts per million]; drawn per recording within +-this."""
    latency_s: NonNeg = 0.002
    """[s] mean delay from the sample to the host's receive time (``t_host``)."""
    jitter_s: NonNeg = 0.0005
    """[s] standard deviation of that delay (host stamps stay increasing)."""
    device_clock: bool = False
    """Whether the device stamps its samples (``t_device``); NaN otherwise, as the real driver gives."""


class HandMotionNoise(StrictModel):
    """MANUS glove tracking noise."""

    keypoint_sigma_m: NonNeg = 0.0015
    """[m] white noise on each keypoint but the wrist, in the operator frame."""
    wrist_position_sigma_m: NonNeg = 0.002
    """[m] white noise on the wrist position (the tracker on the back of the hand)."""
    wrist_rotation_sigma_deg: NonNeg = 0.5
    wrist_bias_m: NonNeg = 0.003
    """[m] a constant calibration offset of the wrist position per recording, drawn within +-this per axis."""


class ObjectPoseNoise(StrictModel):
    """FoundationPose tracking noise (world frame)."""

    position_sigma_m: NonNeg = 0.002
    """[m] per-frame jitter of the position ("a few mm")."""
    rotation_sigma_deg: NonNeg = 1.0
    """[deg] per-frame jitter of the orientation."""
    bias_m: NonNeg = 0.002
    """[m] a constant camera-calibration offset per recording, within +-this per axis."""


class GloveNoiseConfig(StrictModel):
    """Juqiao glove read-out; per-taxel offsets and flicker come from the glove file (``juqiao_glove.toml``)."""

    noise: bool = True
    """False: an ideal glove (no rest offsets, no flicker)."""
    imu_sigma_deg: NonNeg = 1.0
    """[deg] noise of the glove's IMU orientation."""


class GloveFlawsConfig(StrictModel):
    """The real glove's read-out flaws, drawn per taxel for each demonstration (`t2r_toolkit.synth.human.flaws`).
    Defaults: the order of what textile piezoresistive gloves show (see docs/synthetic-demonstrator.md)."""

    enabled: bool = True
    """False: the glove reads the simulated contacts with only its rest offsets and flicker (`GloveNoiseConfig`)."""
    noise_spread: Annotated[float, Field(ge=0, lt=1)] = 0.5
    """Each taxel's read noise is the glove file's ``noise_counts`` times U(1 - spread, 1 + spread)."""
    drift_counts_per_s: NonNeg = 0.3
    """Each taxel's rest level drifts at a rate drawn in +-this [counts/s] (creep, temperature): after the
    calibration window the rest-calibrated baseline is off by up to a few counts."""
    activation_force_n: NonNeg = 0.3
    """[N] a taxel reads nothing below its activation force, drawn in [0.5, 1.5] x this: light contacts are missed."""
    gain_spread: NonNeg = 0.3
    """Each taxel's sensitivity is the glove file's ``newton_per_count`` divided by exp(N(0, spread^2)): the
    layout's one threshold per group is too high for some taxels and too low for others (calibration offsets)."""
    crosstalk: Annotated[float, Field(ge=0, le=0.5)] = 0.12
    """Fraction of a loaded taxel's counts that its neighbours in the grid (same row or column) read too."""
    settle_offset_counts: NonNeg = 1.5
    """When the hand starts moving after the rest, the glove settles on it: each taxel's rest level shifts by
    U(-this, +this) [counts], which the calibration on the rest does not see."""
    flex_counts_per_rad: NonNeg = 0.8
    """[counts/rad] a finger's taxels read this much per radian of the finger's summed flexion (the textile
    stretched over the knuckles), touching or not."""


class TouchBehaviourConfig(StrictModel):
    """How the person touches where the hand's geometry does not tell (`t2r_toolkit.synth.behaviour`): drawn per
    demonstration from its seed and recorded in its metadata (``human_touch``)."""

    enabled: bool = True
    """False: the scripted hand touches exactly as its grasp style says."""
    side_contact_probability: Fraction = 0.25
    """Per grasping finger: the person touches with the side of the finger, not its pad."""
    side_roll_deg: tuple[Annotated[float, Field(ge=0, le=120)], Annotated[float, Field(ge=0, le=120)]] = (50.0, 90.0)
    """[deg] how far round the finger such a contact sits, drawn in this range (the glove's side columns sit at
    35°): the scripted hand has no finger roll, so the glove reads the contact as the rolled finger feels it."""
    resting_finger_probability: Fraction = 0.5
    """The finger next to the grasping ones curls with the grasp and rests near the object without touching it."""
    resting_gap_m: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]] = (0.003, 0.012)
    """[m] the resting finger's gap to the object, drawn in this range (the object-aware reference pulls a fingertip
    within 15 mm fully onto the object)."""
    palm_rest_probability: Fraction = 0.5
    """After letting go, the person lays the heel of the hand on the object for a moment (steadying it); scripted
    for pick, rotate and wipe."""
    palm_rest_force_n: Positive = 1.0
    """[N] the palm's push on the object that ends the descent."""
    palm_rest_s: Positive = 0.5
    """[s] how long the palm rests there."""

    @model_validator(mode="after")
    def _ranges(self):
        for name in ("side_roll_deg", "resting_gap_m"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: the range ({lo}, {hi}) must be (low, high)")
        return self


class HumanTouchConfig(StrictModel):
    """A human touch that disagrees with the geometry as real touch does: the glove's flaws and the person's own
    ways of touching."""

    enabled: bool = True
    """False: both off (the glove reads the simulated contacts, the scripted hand touches as its style says)."""
    glove: GloveFlawsConfig = GloveFlawsConfig()
    behaviour: TouchBehaviourConfig = TouchBehaviourConfig()

    @property
    def flaws(self) -> GloveFlawsConfig | None:
        """The glove flaws to draw (None: off)."""
        return self.glove if self.enabled and self.glove.enabled else None

    @property
    def behaviours(self) -> TouchBehaviourConfig | None:
        """The behaviours to draw (None: off)."""
        return self.behaviour if self.enabled and self.behaviour.enabled else None


class AssistConfig(StrictModel):
    """The weak virtual controller that helps an object along its intended path while the hand touches it
    (DexMachina-style): a PD wrench at the object's centre of mass, bounded, logged per control step."""

    enabled: bool = True
    """False: never help (every attempt is unassisted)."""
    on_retry: bool = True
    """Scripts that do without help (pick, rotate, drawer) get it only from their second attempt on; scripts
    whose task needs it (wipe: keeping the eraser flat) get it on every attempt."""
    max_force_n: NonNeg = 1.5
    """[N] bound on the assisting force (a light object weighs about 1 N)."""
    max_torque_nm: NonNeg = 0.03
    """[N m] bound on the assisting torque."""
    position_tolerance_m: NonNeg = 0.004
    """[m] no help while the object is this close to its intended position (a deadband: a held object that
    does not slip gets none)."""
    rotation_tolerance_deg: NonNeg = 4.0
    kp_force: NonNeg = 150.0
    """[N/m] pull towards the intended position."""
    kd_force: NonNeg = 5.0
    """[N s/m]"""
    kp_torque: NonNeg = 0.5
    """[N m/rad] turn towards the intended orientation."""
    kd_torque: NonNeg = 0.01
    """[N m s/rad]"""


class CameraSimConfig(StrictModel):
    """A camera filming the demonstration: the scene (the person's hand, the object, the table) rendered offscreen
    from the task's camera (`t2r_toolkit.tasks.camera`) and recorded as the camera driver records a real one
    (``/camera/camera/image``, JPEG, with its calibration; ``T_world_cam`` and ``camera_intrinsics`` in the
    metadata). Off by default: rendering costs ~10 ms a frame in software OpenGL."""

    enabled: bool = False
    clock: ClockConfig = ClockConfig(rate_hz=30.0, drift_ppm=50.0, latency_s=0.03, jitter_s=0.003, device_clock=True)
    """A 30 Hz camera that stamps its frames, ~30 ms from exposure to the host."""
    width: Annotated[int, Field(ge=16, le=4096)] = 320
    """[px] the image width; the height keeps the task camera's aspect (240)."""
    quality: Annotated[int, Field(ge=1, le=100)] = 90
    """JPEG quality."""


class SynthConfig(StrictModel):
    """Everything the synthetic demonstrator can be configured with."""

    hand_motion: ClockConfig = ClockConfig(rate_hz=90.0, drift_ppm=200.0, latency_s=0.004, jitter_s=0.0008)
    """MANUS via its ZMQ bridge: ~90 Hz, no device clock."""
    glove: ClockConfig = ClockConfig(rate_hz=100.0, drift_ppm=100.0, latency_s=0.002, jitter_s=0.0004)
    """Juqiao over USB serial: 100 Hz, no device clock."""
    object_pose: ClockConfig = ClockConfig(rate_hz=30.0, drift_ppm=50.0, latency_s=0.045, jitter_s=0.004,
                                           device_clock=True)
    """FoundationPose: 30 Hz camera frames, stamped by the camera, ~45 ms of inference before the host has them."""
    hand_noise: HandMotionNoise = HandMotionNoise()
    object_noise: ObjectPoseNoise = ObjectPoseNoise()
    glove_noise: GloveNoiseConfig = GloveNoiseConfig()
    touch: HumanTouchConfig = HumanTouchConfig()
    """The glove's flaws and the person's ways of touching (``[touch] enabled = false``: neither)."""
    assist: AssistConfig = AssistConfig()
    camera: CameraSimConfig = CameraSimConfig()
    """The camera's view of the demonstration (``[camera] enabled = true``, ``t2r demo synth --camera``)."""
    control_hz: Positive = 100.0
    """Rate of the scripted human's commands (the physics steps at the scene's 2 ms)."""
    rest_s: Positive = 1.2
    """[s] the hand rests open, touching nothing, before it moves: the unloaded stretch that calibrates the
    glove's thresholds (the layout's calibration window is 1 s)."""
    keep_completion: Annotated[float, Field(gt=0, le=1)] = 0.9
    """A demonstration is kept when the task's tracker reaches this completion without failing."""
    max_attempts: Annotated[int, Field(ge=1)] = 4
    """Tries per requested demonstration (each with a new demonstrator seed) before giving up."""
    speeds: dict[str, Positive] = Field(default_factory=lambda: {"slow": 0.75, "normal": 1.0, "fast": 1.3})
    """Named speed variants: multiply every motion's speed (durations divide by it)."""
    timing_jitter: Annotated[float, Field(ge=0, lt=0.5)] = 0.1
    """Each motion segment's duration varies by up to +-this fraction per demonstration (a person is never
    exactly on time)."""
    max_duration_s: Positive = 30.0
    """[s] a script running longer than this is cut (and the attempt fails)."""


def load_synth_config(path: str | Path) -> SynthConfig:
    """A `SynthConfig` from a TOML file holding any subset of its fields; a table (``[object_pose]``) changes only
    the fields it names, the others keep their defaults."""
    raw = read_toml(path, "synthetic demonstrator config")
    return validate(SynthConfig, _merge(SynthConfig().model_dump(), raw), path)


def _merge(base: dict, changes: dict) -> dict:
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and key != "speeds":
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out

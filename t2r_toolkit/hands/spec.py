"""The hand description: one TOML file per hand and side, validated on load.

Every field is documented in ``docs/hand-file.md``. Names inside the file (joints,
bodies, sites, geoms) are resolved against the compiled model by
`t2r_toolkit.hands.check`; this module only checks the file's own structure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, PrivateAttr, field_validator, model_validator

from t2r_toolkit.config import StrictModel, read_toml, unique, validate
from t2r_toolkit.errors import ConfigError, T2RError
from t2r_toolkit.hands.robot_section import RobotConfig

HUMAN_REGIONS = ("T1", "T2", "T3", "T4", "T5", "P1", "P2", "P3", "P4")
"""Semantic human tactile regions: fingertips thumb..little (T1-T5), palm quadrants (P1-P4)."""

NUM_HUMAN_KEYPOINTS = 21
MANO_BONES = ((0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (0, 9), (9, 10), (10, 11), (11, 12),
              (0, 13), (13, 14), (14, 15), (15, 16), (0, 17), (17, 18), (18, 19), (19, 20), (5, 9), (9, 13), (13, 17))
"""The bones between the 21 MANO keypoints (wrist 0; thumb 1-4, index 5-8, middle 9-12, ring 13-16, little 17-20)."""
MANO_TIPS = (4, 8, 12, 16, 20)
"""The MANO keypoints of the human fingertip regions T1..T5."""

# Every number of a hand file is finite (``inf``/``nan`` are valid TOML floats: refused here) and within a range
# that a real hand can have; an out-of-range value is a one-line error naming the field.
Finite = Annotated[float, Field(allow_inf_nan=False)]
Vec3 = Annotated[list[Annotated[float, Field(allow_inf_nan=False, ge=-1.0, le=1.0)]],
                 Field(min_length=3, max_length=3)]
"""A position [m] within a metre of its frame's origin."""
Quat = Annotated[list[Finite], Field(min_length=4, max_length=4)]
Angles = Annotated[list[Annotated[float, Field(allow_inf_nan=False, ge=-2 * np.pi, le=2 * np.pi)]],
                   Field(min_length=3, max_length=3)]
"""Roll, pitch, yaw [rad] within one turn either way."""
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Gain = Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]
"""A stiffness, gain or force (0, 1e6]."""
Damping = Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]
MAX_SCALE = 10.0
"""Largest human-to-robot scale: a robot hand ten times the human's."""


class Pose(StrictModel):
    """A rigid transform: ``pos`` [m] and either ``quat`` (wxyz) or ``rpy`` [rad, fixed-axis XYZ]."""

    pos: Vec3 = [0.0, 0.0, 0.0]
    quat: Quat | None = None
    rpy: Angles | None = None

    @model_validator(mode="after")
    def _one_rotation(self) -> Pose:
        if self.quat is not None and self.rpy is not None:
            raise ValueError("give either quat or rpy, not both")
        if self.quat is not None and not np.isclose(np.linalg.norm(self.quat), 1.0, atol=1e-3):
            raise ValueError(f"quat must be a unit quaternion (wxyz), norm is {np.linalg.norm(self.quat):.4f}")
        return self

    def wxyz(self) -> np.ndarray:
        """The rotation as a unit quaternion, wxyz."""
        if self.quat is not None:
            q = np.asarray(self.quat, float)
            return q / np.linalg.norm(q)
        if self.rpy is not None:
            return rpy_to_wxyz(self.rpy)
        return np.array([1.0, 0.0, 0.0, 0.0])

    def matrix(self) -> np.ndarray:
        """The transform as a 4x4 homogeneous matrix."""
        T = np.eye(4)
        T[:3, :3] = wxyz_to_matrix(self.wxyz())
        T[:3, 3] = self.pos
        return T


class Base(StrictModel):
    """The wrist/base body the arm (or floating base) moves, and how it sits on the human wrist."""

    body: str
    mount: Pose = Pose()
    """T_wrist_base: the pose of ``body`` in the human wrist (operator) frame."""
    position_kp: Gain = 2000.0
    """Floating-base translation gain [N/m] (the arm is stiff)."""
    rotation_kp: Gain = 50.0
    """Floating-base rotation gain [N m / rad]."""


class JointGains(StrictModel):
    kp: Gain | None = None
    kv: Damping | None = None
    force_limit: Gain | None = None


class Actuators(StrictModel):
    """Position actuators added on every joint of ``joints`` (order = action order)."""

    kp: Gain
    """Position gain [N m / rad]."""
    kv: Damping = 0.0
    """Velocity damping of the actuator [N m s / rad]."""
    force_limit: Gain | None = None
    """Actuator torque limit [N m]; default: the joint's ``actuatorfrcrange`` from the model, if any."""
    armature: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] | None = None
    """Reflected rotor inertia added to every actuated joint [kg m^2]; none keeps the model's own.
    Light URDF links without it make stiff position control unstable at the usual 2 ms step."""
    joints: dict[str, JointGains] = {}
    """Per-joint overrides, by joint name."""
    from_model: bool = False
    """Use the actuators the model file already defines instead of adding position actuators."""


class Keypoint(StrictModel):
    """A human keypoint (MANO/MediaPipe index 0-20) and the robot frame that should follow it."""

    human: Annotated[int, Field(ge=0, lt=NUM_HUMAN_KEYPOINTS)]
    frame: str
    type: Literal["site", "body"] = "site"
    weight: Annotated[float, Field(ge=0, le=1e3, allow_inf_nan=False)] = 1.0


class Region(StrictModel):
    """A robot tactile region: the geoms whose contact force it sums, its human pair, its real sensor."""

    geoms: Annotated[list[str], Field(min_length=1)]
    human: str
    """The human region it pairs with (T1-T5, P1-P4)."""
    sensor: str | None = None
    """The real sensor channel measuring it, ``DRIVER:CHANNEL`` (e.g. ``twintac:0``, ``fsr:2``)."""
    description: str = ""

    @field_validator("human")
    @classmethod
    def _known_region(cls, value: str) -> str:
        if value not in HUMAN_REGIONS:
            raise ValueError(f"unknown human region {value!r}; expected one of {', '.join(HUMAN_REGIONS)}")
        return value

    @field_validator("sensor")
    @classmethod
    def _sensor_channel(cls, value: str | None) -> str | None:
        if value is not None:
            driver, _, channel = value.partition(":")
            if not driver or not channel.isdigit():
                raise ValueError(f"sensor must be DRIVER:CHANNEL (e.g. 'twintac:0'), got {value!r}")
        return value


class ResidualLimits(StrictModel):
    """Largest residual |a_i| the RL teacher may add to the reference without penalty."""

    default: NonNegFloat = 0.3
    """Finger joints [rad]."""
    joints: dict[str, NonNegFloat] = {}
    base_position: NonNegFloat = 0.02
    """Floating-base translation [m]."""
    base_rotation: NonNegFloat = 0.1
    """Floating-base rotation [rad]."""


class Retarget(StrictModel):
    """Defaults for the kinematic retargeter."""

    scale: Annotated[float, Field(gt=0, le=MAX_SCALE, allow_inf_nan=False)] = 1.0
    """Human keypoint vectors are multiplied by this before becoming robot targets."""
    lowpass_cutoff_hz: Annotated[float, Field(gt=0, le=1e3, allow_inf_nan=False)] | None = 8.0
    """First-order low-pass [Hz] on the keypoint and wrist targets before IK; none disables it."""
    posture_cost: Annotated[float, Field(ge=0, le=1e3, allow_inf_nan=False)] = 1e-3


CollisionGeoms = Literal["model", "capsules"]
COLLISION_GEOMS = ("model", "capsules")


class Collision(StrictModel):
    drop_missing_meshes: bool = False
    """Drop collision geoms whose mesh file is missing (with a warning) instead of failing."""
    geoms: CollisionGeoms = "model"
    """``model``: the collision geoms as the model file has them; ``capsules``: each box, cylinder, ellipsoid and
    mesh replaced by its fitted capsule (or sphere) where that keeps its surface within `tolerance`
    (`t2r_toolkit.hands.primitives`): cheaper contacts, the same region geoms by name."""
    tolerance: Annotated[float, Field(gt=0, le=0.05, allow_inf_nan=False)] = 0.005
    """[m] the largest surface deviation of a fitted capsule; a geom that no capsule fits this closely stays."""


def check_collision_geoms(geoms: str | None) -> None:
    """A `T2RError` naming ``--collision`` unless ``geoms`` is None or one of `COLLISION_GEOMS`."""
    if geoms not in (None, *COLLISION_GEOMS):
        raise T2RError(f"--collision {geoms!r}: expected {' or '.join(COLLISION_GEOMS)}")


def with_collision(spec: HandSpec, geoms: str | None) -> HandSpec:
    """``spec`` with ``collision.geoms = geoms`` (the CLI's ``--collision``); None keeps the hand file's."""
    check_collision_geoms(geoms)
    if geoms is None or geoms == spec.collision.geoms:
        return spec
    collision = spec.collision.model_copy(update={"geoms": geoms})
    return spec.model_copy(update={"collision": collision})  # keeps the file it was read from


class HandSpec(StrictModel):
    """A validated hand file. Build its runtime model with `t2r_toolkit.hands.model.build_hand`."""

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    aliases: list[str] = []
    side: Literal["right", "left"]
    description: str = ""
    model: str
    """MJCF (.xml) or URDF (.urdf) path, relative to this file."""
    joints: Annotated[list[str], Field(min_length=1)]
    """The actuated joints, in action order."""
    base: Base
    actuators: Actuators
    keypoints: list[Keypoint] = []
    tactile_regions: dict[str, Region] = {}
    residual_limits: ResidualLimits = ResidualLimits()
    retarget: Retarget = Retarget()
    collision: Collision = Collision()
    robot: RobotConfig | None = None
    """The real hand's motors (`t2r_toolkit.hands.robot_section`); None: the hand is simulated only."""

    _file: Path = PrivateAttr(default=Path("<memory>"))
    _allow_outside: bool = PrivateAttr(default=False)

    @field_validator("joints")
    @classmethod
    def _unique_joints(cls, joints: list[str]) -> list[str]:
        return unique(joints, "joint")

    @property
    def file(self) -> Path:
        """The TOML file this spec was read from."""
        return self._file

    @property
    def folder(self) -> Path:
        """The hand's folder (the TOML file's): the model and every file it reads stay inside it."""
        return self._file.parent.resolve()

    @property
    def allow_outside(self) -> bool:
        """The user allowed the model and its files to lie outside `folder` (``--allow-outside``)."""
        return self._allow_outside

    @property
    def model_path(self) -> Path:
        return (self.folder / self.model).resolve()

    def contained(self, path: Path, field: str, what: str) -> Path:
        """``path`` resolved; a `ConfigError` on ``field`` when it leaves `folder` and that was not allowed."""
        path = Path(path).resolve()
        if not self._allow_outside and not path.is_relative_to(self.folder):
            raise ConfigError(self._file.name, field, f"{what} {str(path)!r} lies outside the hand's folder "
                              f"({self.folder}); pass --allow-outside to read it")
        return path

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def region_names(self) -> list[str]:
        return list(self.tactile_regions)


def load_hand_spec(path: Path | str, *, allow_outside: bool = False) -> HandSpec:
    """Read and validate a hand TOML file; every problem is a `ConfigError` naming file and field.

    The model file must lie in the hand file's folder unless ``allow_outside``."""
    return parse_hand_spec(read_toml(path, "hand file"), path, allow_outside=allow_outside)


def find_hand(name_or_path: str, *, allow_outside: bool = False, collision: str | None = None) -> HandSpec:
    """A registered hand by name or alias, or a hand file by path (a ``.toml`` name, or an existing file): its
    model and the files it reads inside the file's folder unless ``allow_outside`` (``--allow-outside``);
    ``collision`` overrides its ``collision.geoms`` (``--collision``, `with_collision`)."""
    check_collision_geoms(collision)  # before any file is read
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.is_file():
        return with_collision(load_hand_spec(path, allow_outside=allow_outside), collision)
    from t2r_toolkit.plugins import get_plugins

    return with_collision(get_plugins().hands.get(name_or_path), collision)


def parse_hand_spec(raw: dict, path: Path | str, *, allow_outside: bool = False) -> HandSpec:
    spec = validate(HandSpec, raw, path)
    spec._file = Path(path).resolve()
    spec._allow_outside = allow_outside
    spec.contained(spec.model_path, "model", "model file")
    return spec


# -- small rotation helpers (wxyz, MuJoCo's order) ----------------------------------------------
def rpy_to_wxyz(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes X, Y, Z: R = Rz(y) Ry(p) Rx(r)) to a wxyz quaternion."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def wxyz_to_matrix(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])

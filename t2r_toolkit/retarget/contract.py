"""The retargeter contract: what every retargeter (kinematic, teacher, student, a plugin's) declares, receives and
returns.

A retargeter declares what it `Needs`; the caller (offline: `t2r_toolkit.retarget.offline.run_retargeter`; live:
`t2r collect`) gives it exactly that, one `Observation` per tick, and gets one `RobotTarget` back::

    kind = retargeter_type("kinematic:contact")          # t2r_toolkit.retarget.registry
    retargeter = kind.build(spec, argument=None, geometry=task_object_geometry(build))
    target = retargeter.push(Observation(t, hand=frame, object_pose=pose))

A retargeter that needs the future of the demonstration (a teacher: ``Needs(future=True)``) implements
`OfflineRetargeter.retarget_prepared` instead of ``push`` and is refused by the live loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.reference.guards import Status
from t2r_toolkit.types import HandMotionFrame

if TYPE_CHECKING:
    from t2r_toolkit.demo.prepare import PreparedDemo

Progress = Callable[[int, int], None]
"""``progress(done, total)``, called while a batch runs."""


@dataclass(frozen=True)
class Needs:
    """What a retargeter asks its caller for (everything off: the hand motion alone)."""

    object_pose: bool = False
    """`Observation.object_pose`: the tracked object pose every tick."""
    object_geometry: bool = False
    """An `ObjectGeometry` when it is built (the task's object, cut from its scene)."""
    human_touch: bool = False
    """`Observation.touch`: the human's binarised touch on the hand's regions every tick."""
    history: int = 1
    """`Observation.history` holds this many observations, the current one last (1: the current one only)."""
    future: bool = False
    """The whole demonstration at once (offline only, e.g. a teacher): `OfflineRetargeter`."""

    def __post_init__(self) -> None:
        if not (isinstance(self.history, int) and self.history >= 1):
            raise T2RError(f"Needs.history must be an int >= 1, got {self.history!r}")

    def describe(self) -> str:
        parts = [name.replace("_", " ") for name in ("object_pose", "object_geometry", "human_touch", "future")
                 if getattr(self, name)]
        if self.history > 1:
            parts.append(f"history {self.history}")
        return ", ".join(parts) or "hand motion"


@dataclass(frozen=True)
class Observation:
    """Everything a retargeter gets for one tick; the optional parts only when its `Needs` ask for them."""

    t: float
    """[s] the tick's time (the hand-motion frame's)."""
    hand: HandMotionFrame
    """The human hand motion: operator-frame keypoints (21, 3) [m] and T_world_wrist."""
    object_pose: np.ndarray | None = None
    """(7,) T_world_obj [x y z qw qx qy qz]; None when not asked for, or not tracked at this tick."""
    touch: np.ndarray | None = None
    """(K,) bool: the human's touch on the hand's tactile regions (the hand file's region order)."""
    history: tuple[Observation, ...] = ()
    """The last `Needs.history` observations, oldest first, this one last (fewer at the start of a stream)."""


@dataclass(frozen=True)
class RobotTarget:
    """What a retargeter outputs for one frame of human motion."""

    t: float
    """[s] the input frame's time."""
    q: np.ndarray
    """(dof,) [rad] joint targets in the hand file's joint order, always inside the joint limits."""
    base_pose: np.ndarray | None = None
    """(7,) world pose of the base body [x y z qw qx qy qz] (free wrist), None with a fixed wrist."""
    q_base: np.ndarray | None = None
    """(6,) floating-base joint targets (slides x y z [m], hinges x y z [rad]) with a free wrist."""
    timing: Mapping[str, float] = field(default_factory=dict)
    """``total_ms`` (the whole push), ``ik_ms`` (targets + solve), ``iterations``."""
    status: Status = "ok"
    """ok | held (the last output repeated) | rejected (held too long) | reacquired (accepted after a jump)."""
    reason: str | None = None
    """Why the frame was held, rejected or re-acquired."""
    flags: tuple[str, ...] = ()
    """``pinch:FINGER`` (a pinch projection is active), ``collision`` (a collision limit was active)."""
    error_m: float = math.nan
    """[m] largest distance between a keypoint frame and its target after the solve (NaN when held)."""
    contact: np.ndarray | None = None
    """(K,) [0, 1] the retargeter's own prediction of the robot's region contacts, when it makes one."""

    @property
    def held(self) -> bool:
        return self.status in ("held", "rejected")


@dataclass(frozen=True)
class RetargetResult:
    """A whole retargeted sequence (T frames)."""

    hand: str
    joints: tuple[str, ...]
    t: np.ndarray
    """(T,) [s]"""
    q: np.ndarray
    """(T, dof) [rad] in ``joints`` order."""
    base_pose: np.ndarray | None
    """(T, 7) world poses of the base body (free wrist) or None."""
    q_base: np.ndarray | None
    """(T, 6) floating-base joint targets (free wrist) or None."""
    status: np.ndarray
    """(T,) str: ok | held | rejected | reacquired."""
    reasons: tuple[str | None, ...]
    error_m: np.ndarray
    """(T,) [m] keypoint error after each solve (NaN where held)."""
    ms: np.ndarray
    """(T,) [ms] time per frame."""

    @property
    def held(self) -> np.ndarray:
        return np.isin(self.status, ("held", "rejected"))

    def counts(self) -> dict[str, int]:
        values, counts = np.unique(self.status, return_counts=True)
        return {str(v): int(c) for v, c in zip(values, counts)}

    def save(self, path: str | Path) -> Path:
        """``.npy``: the (T, dof) joint targets only; ``.npz``: every array (q, base_pose, q_base, t, status, held,
        error_m, ms, joints)."""
        path = Path(path)
        if path.suffix == ".npy":
            np.save(path, self.q)
        elif path.suffix == ".npz":
            arrays = {"q": self.q, "t": self.t, "status": self.status.astype(str), "held": self.held,
                      "error_m": self.error_m, "ms": self.ms, "joints": np.array(self.joints)}
            if self.base_pose is not None:
                arrays["base_pose"], arrays["q_base"] = self.base_pose, self.q_base
            np.savez(path, **arrays)
        else:
            raise T2RError(f"{path}: unknown output type {path.suffix!r}; expected .npy (joint targets) or .npz (all)")
        return path


@runtime_checkable
class Retargeter(Protocol):
    """Streaming retargeter of one hand: one `RobotTarget` per `Observation`."""

    spec: HandSpec
    needs: Needs

    def push(self, obs: Observation) -> RobotTarget:
        ...

    def reset(self) -> None:
        ...


@runtime_checkable
class OfflineRetargeter(Protocol):
    """A retargeter that needs the whole demonstration (``needs.future``)."""

    spec: HandSpec
    needs: Needs

    def retarget_prepared(self, demo: PreparedDemo, *, progress: Progress | None = None) -> RetargetResult:
        ...


Builder = Callable[..., "Retargeter | OfflineRetargeter"]
"""``build(spec, *, argument, geometry) -> retargeter``: ``argument`` is the part after ``NAME:`` (or None),
``geometry`` the `ObjectGeometry` when the retargeter needs it (else None)."""


@dataclass(frozen=True)
class RetargeterType:
    """What a plugin registers with ``register(name, RetargeterType(...))`` in its ``t2r_retargeters`` hook."""

    build: Builder
    needs: Needs = Needs()
    summary: str = ""
    """One line for ``--help`` and ``t2r plugins``."""
    argument: str | None = None
    """The name of the argument after ``NAME:`` (``RUN`` for ``teacher:RUN``), None when it takes none."""
    argument_optional: bool = False
    """``NAME`` alone is valid too (``student``: the shipped one; ``student:RUN``: a run's)."""
    needs_for: Callable[[str | None], Needs] | None = None
    """The needs of one argument (a run folder's own), when they depend on it; else `needs`."""

    def needs_of(self, argument: str | None) -> Needs:
        return self.needs if self.needs_for is None else self.needs_for(argument)


def resolve_hand(hand: HandSpec | str) -> HandSpec:
    """A hand spec, or a registered hand's by name or alias."""
    if isinstance(hand, HandSpec):
        return hand
    from t2r_toolkit.plugins import get_plugins

    return get_plugins().hands.get(hand)

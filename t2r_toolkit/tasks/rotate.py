"""Object rotation: lift the object and rotate it in hand by at least 180 degrees without dropping it.

The rotation is accumulated, not read off the final orientation: every update adds the step's rotation about the
task axis (``axis`` in the world frame, or in the object's own frame for ``axis_frame = "object"``), i.e. the
integral of ``omega . axis`` dt, unwrapped through any number of turns. Only steps during which the object is held
count: it is off the table (farther than ``hold_gap`` from it) before and after the step; spinning it on the table
does not count. Completion = peak |accumulated angle| / ``goal_angle``, capped at 1.

Failure: the object falls off the table, or it comes to rest on the table with no hand touching it after being
held and before the goal angle was reached (dropped); plus the shared safety checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np
from pydantic import Field, field_validator

from t2r_toolkit.tasks.base import (
    OBJECT_BODY,
    OBJECT_JOINT,
    Goal,
    ObjectTaskConfig,
    Sampler,
    Task,
    TaskInstance,
    add_free_object,
    add_table,
    hand_start,
    object_top_z,
    safety_limits,
)
from t2r_toolkit.tasks.objects import ObjectConfig, catalogue
from t2r_toolkit.tasks.tracker import TaskTracker


class RotateConfig(ObjectTaskConfig):
    objects: dict[str, ObjectConfig] = Field(default_factory=lambda: catalogue("cube", "cylinder", "capsule", "bottle"))
    object_xy: tuple[float, float] = (0.0, 0.0)
    goal_angle: float = math.pi
    """[rad] the paper's 180 degrees."""
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """The rotation axis (normalised on use): world z, a turn about the vertical."""
    axis_frame: Literal["world", "object"] = "world"
    """``object``: ``axis`` is fixed in the object (e.g. a capsule's long axis, object z)."""
    hold_gap: float = 0.01
    """[m] object-table distance above which the object counts as held up."""
    rest_gap: float = 0.002
    """[m] object-table distance below which the object is back on the table."""

    @field_validator("axis")
    @classmethod
    def _nonzero(cls, v):
        if np.linalg.norm(v) < 1e-9:
            raise ValueError("the rotation axis must be non-zero")
        return v


@dataclass(frozen=True)
class RotateGoal(Goal):
    goal_angle: float
    """[rad]"""
    axis: tuple[float, float, float]
    """Unit axis, in ``axis_frame``."""
    axis_frame: str
    hold_gap: float
    rest_gap: float


class RotateTask(Task):
    name = "rotate"
    description = "Object rotation: rotate the object in hand by at least 180 degrees while retaining it."
    metric = "accumulated rotation about the task axis while held / 180 deg, capped at 1"
    config_type = RotateConfig

    def build(self, scene: mujoco.MjSpec, *, object: str | None = None, seed: int, randomize: bool = True
              ) -> TaskInstance:
        cfg: RotateConfig = self.config
        name, _ = self.object_config(object)
        sampler = Sampler(seed, randomize)
        table = add_table(scene, cfg.table)
        obj = add_free_object(scene, cfg, name, sampler)
        axis = tuple(float(a) for a in np.asarray(cfg.axis) / np.linalg.norm(cfg.axis))
        goal = RotateGoal(goal_angle=cfg.goal_angle, axis=axis, axis_frame=cfg.axis_frame, hold_gap=cfg.hold_gap,
                          rest_gap=cfg.rest_gap)
        return TaskInstance(task=self.name, seed=seed, object=obj, object_body=OBJECT_BODY, object_joint=OBJECT_JOINT,
                            goal=goal, limits=safety_limits(cfg), table=table, fixture_geoms=(table.geom,),
                            success_level=cfg.success_level,
                            hand_start_pos_world=hand_start(cfg, obj.pose_world[:2], object_top_z(obj)),
                            tracker_type=RotateTracker)


class RotateTracker(TaskTracker):
    """Integrates the held object's rotation about the task axis."""

    def __init__(self, instance, model, *, hands=None):
        super().__init__(instance, model, hands=hands)
        self.angle = 0.0
        """[rad] signed rotation accumulated while held."""
        self.peak = 0.0
        """[rad] largest |angle| so far."""
        self.ever_held = False
        self._held = False
        self._quat: np.ndarray | None = None
        self._step = np.zeros(3)

    def _update(self, model, data):
        goal: RotateGoal = self.instance.goal
        _, quat = self.object_pose(data)
        gap = self.object_gap(model, data, self.fixture_geoms)
        held = gap > goal.hold_gap
        if held and self._held and self._quat is not None:
            mujoco.mju_subQuat(self._step, quat, self._quat)  # rotation vector from the last pose, its frame
            if goal.axis_frame == "world":
                R = np.zeros(9)
                mujoco.mju_quat2Mat(R, self._quat)
                step = R.reshape(3, 3) @ self._step
            else:
                step = self._step
            self.angle += float(step @ np.asarray(goal.axis))
            self.peak = max(self.peak, abs(self.angle))
        self._held, self._quat = held, quat
        self.ever_held |= held
        if self.ever_held and gap < goal.rest_gap and self.completion() < 1.0 and not self.hand_touches_object(data):
            return (f"object dropped: back on the table after {math.degrees(self.peak):.0f} deg of "
                    f"{math.degrees(goal.goal_angle):.0f} deg")
        return None

    def completion(self) -> float:
        return min(1.0, self.peak / self.instance.goal.goal_angle)

    @property
    def stage(self) -> str:
        if self.completion() >= 1.0:
            return "done"
        if self._held:
            return "held"
        return "released" if self.ever_held else "on_table"

    def details(self) -> dict[str, float]:
        return {"angle_rad": self.angle, "peak_rad": self.peak, "peak_deg": math.degrees(self.peak)}

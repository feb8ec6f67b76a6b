"""Pick-and-place: grasp an object on the table and release it inside a target region.

Completion (the paper's four stages, 25 % each, achieved in this order only):

1. **reach**: a hand geom comes within ``reach_distance`` of the object (or touches it);
2. **pick**: the object's centre is ``lift_height`` above where it started, clear of the table;
3. **move**: the object, still clear of the table, is within ``move_radius`` (horizontally) of the target centre;
4. **place**: the object rests on the table with its centre inside the target disc, slower than ``place_speed``,
   and no hand touches it (released).

Failure: the object falls off the table, or, once picked and before being placed, it comes to rest on the table
with no hand touching it outside the target region (dropped); plus the shared safety checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import Field

from t2r_toolkit.tasks.base import (
    OBJECT_BODY,
    OBJECT_JOINT,
    TASK_PREFIX,
    Goal,
    ObjectTaskConfig,
    Sampler,
    Task,
    TaskInstance,
    add_free_object,
    add_marker,
    add_table,
    hand_start,
    object_top_z,
    safety_limits,
)
from t2r_toolkit.tasks.objects import ObjectConfig, catalogue
from t2r_toolkit.tasks.tracker import TaskTracker

STAGES = ("reach", "pick", "move", "place")


class PickConfig(ObjectTaskConfig):
    objects: dict[str, ObjectConfig] = Field(default_factory=lambda: catalogue("cube", "cylinder", "sphere", "mug", "bottle", "large_cube"))
    object_xy: tuple[float, float] = (0.0, -0.10)
    target_xy: tuple[float, float] = (0.0, 0.12)
    """[m] nominal centre of the target region on the table; 0.22 m from the object, on the operator's left."""
    target_xy_jitter: tuple[float, float] = (0.03, 0.03)
    target_radius: float = 0.06
    """[m] the target disc; a placed object's centre must lie inside it."""
    reach_distance: float = 0.01
    """[m] hand-object distance that counts as reached."""
    lift_height: float = 0.05
    """[m] rise of the object's centre that counts as picked."""
    move_radius: float = 0.08
    """[m] horizontal distance to the target centre that counts as moved above it."""
    clear_gap: float = 0.005
    """[m] object-table distance above which the object is off the table."""
    rest_gap: float = 0.002
    """[m] object-table distance below which the object is on the table."""
    place_speed: float = 0.05
    """[m/s] the object must be slower than this to count as resting."""


@dataclass(frozen=True)
class PickGoal(Goal):
    target_pos_world: tuple[float, float, float]
    """[m] centre of the target disc, on the table top."""
    target_radius: float
    reach_distance: float
    lift_z: float
    """[m] world height the object's centre must reach to count as picked."""
    move_radius: float
    clear_gap: float
    rest_gap: float
    place_speed: float


class PickTask(Task):
    name = "pick"
    description = "Pick-and-place: grasp the object and release it inside the target region."
    metric = "stages reach, pick, move, place, 25% each, in order"
    config_type = PickConfig

    def build(self, scene: mujoco.MjSpec, *, object: str | None = None, seed: int, randomize: bool = True
              ) -> TaskInstance:
        cfg: PickConfig = self.config
        name, _ = self.object_config(object)
        sampler = Sampler(seed, randomize)
        table = add_table(scene, cfg.table)
        obj = add_free_object(scene, cfg, name, sampler)
        tx, ty = sampler.jitter(cfg.target_xy, cfg.target_xy_jitter)
        add_marker(scene, TASK_PREFIX + "target", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                   size=(cfg.target_radius, 0.0005), pos=(tx, ty, cfg.table.top_z + 0.0005), rgba=(0.2, 0.8, 0.3, 0.5))
        goal = PickGoal(target_pos_world=(tx, ty, cfg.table.top_z), target_radius=cfg.target_radius,
                        reach_distance=cfg.reach_distance, lift_z=obj.pose_world[2] + cfg.lift_height,
                        move_radius=cfg.move_radius, clear_gap=cfg.clear_gap, rest_gap=cfg.rest_gap,
                        place_speed=cfg.place_speed)
        return TaskInstance(task=self.name, seed=seed, object=obj, object_body=OBJECT_BODY,
                            object_joint=OBJECT_JOINT, goal=goal, limits=safety_limits(cfg),
                            table=table, fixture_geoms=(table.geom,), success_level=cfg.success_level,
                            hand_start_pos_world=hand_start(cfg, obj.pose_world[:2], object_top_z(obj)),
                            tracker_type=PickTracker)


class PickTracker(TaskTracker):
    """Counts the stages achieved in order; see the module docstring."""

    def __init__(self, instance, model, *, hands=None):
        super().__init__(instance, model, hands=hands)
        self.achieved = 0
        """Number of stages achieved, 0-4."""
        self._target_dist = np.nan
        self._gap = np.nan
        dof = model.jnt_dofadr[self.object_joint_id]
        self._lin_vel = slice(dof, dof + 3)  # a free joint's linear velocity, world frame

    def _update(self, model, data):
        goal: PickGoal = self.instance.goal
        pos, _ = self.object_pose(data)
        gap = self.object_gap(model, data, self.fixture_geoms)
        clear = gap > goal.clear_gap
        resting = gap < goal.rest_gap and np.linalg.norm(data.qvel[self._lin_vel]) < goal.place_speed
        dist = float(np.linalg.norm(pos[:2] - np.asarray(goal.target_pos_world[:2])))
        self._target_dist, self._gap = dist, gap
        released = None  # computed once, only when needed
        while self.achieved < len(STAGES):
            stage = STAGES[self.achieved]
            if stage == "reach":
                ok = self.hand_within(model, data, goal.reach_distance)
            elif stage == "pick":
                ok = clear and pos[2] >= goal.lift_z
            elif stage == "move":
                ok = clear and dist <= goal.move_radius
            else:
                released = not self.hand_touches_object(data)
                ok = resting and dist <= goal.target_radius and released
            if not ok:
                break
            self.achieved += 1
        if 2 <= self.achieved < 4 and resting and dist > goal.target_radius:
            released = not self.hand_touches_object(data) if released is None else released
            if released:
                return f"object dropped: it came to rest {dist:.3f} m from the target centre (radius " \
                       f"{goal.target_radius:.3f} m) before being placed"
        return None

    def completion(self) -> float:
        return self.achieved / len(STAGES)

    @property
    def stage(self) -> str:
        """The last stage achieved (``start`` before reaching)."""
        return STAGES[self.achieved - 1] if self.achieved else "start"

    def details(self) -> dict[str, float]:
        return {"stages": float(self.achieved), "target_distance_m": self._target_dist, "table_gap_m": self._gap}

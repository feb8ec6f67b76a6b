"""Board wiping: grasp the eraser and rub out the marked region of a board lying on the table.

The marked rectangle is split into square-ish cells (``cell_size``). At every update in which the eraser presses
on the board with a total normal force of at least ``min_force``, the cells under its **bottom face** (the box face
whose outward normal points most downwards, tilted at most ``max_tilt`` from the board normal, and within
``face_gap`` of the board surface) are erased. Completion = erased cells / marked cells.

Failure: the eraser falls off the table; plus the shared safety checks (the board is a fixture: hands must not
push into it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import Field

from t2r_toolkit.errors import ConfigError
from t2r_toolkit.tasks.base import (
    OBJECT_BODY,
    OBJECT_JOINT,
    TASK_PREFIX,
    Goal,
    ObjectTaskConfig,
    Range,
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

BOARD_GEOM = TASK_PREFIX + "board"
MARK_GEOM = TASK_PREFIX + "mark"


class WipeConfig(ObjectTaskConfig):
    objects: dict[str, ObjectConfig] = Field(default_factory=lambda: catalogue("eraser"))
    object_xy: tuple[float, float] = (0.0, -0.17)
    """[m] the eraser starts on the table in front of the board's near edge (the operator's right)."""
    object_yaw: Range = (-0.3, 0.3)
    board_xy: tuple[float, float] = (0.0, 0.06)
    board_xy_jitter: tuple[float, float] = (0.02, 0.02)
    board_size: tuple[float, float, float] = (0.32, 0.22, 0.012)
    """[m] x, y, thickness of the board lying on the table."""
    mark_size_x: Range = (0.10, 0.14)
    mark_size_y: Range = (0.06, 0.08)
    mark_offset_jitter: tuple[float, float] = (0.03, 0.02)
    """[m] half-width of the uniform offset of the marked rectangle from the board centre."""
    cell_size: float = 0.005
    """[m] side of an erasable cell (rounded so that whole cells tile the mark)."""
    min_force: float = 1.0
    """[N] eraser-board normal force needed to erase: more than an eraser's weight, i.e. a hand presses."""
    max_tilt: float = math.radians(20)
    """[rad] the bottom face may tilt this much from the board and still erase."""
    face_gap: float = 0.003
    """[m] the bottom face's centre must be this close to the board surface."""
    success_level: float = Field(0.95, gt=0.0, le=1.0)
    """The mark counts as removed at 95 %: cells on the edge of the mark are hard to cover exactly."""


@dataclass(frozen=True)
class WipeGoal(Goal):
    board_geom: str
    board_top_z: float
    """[m] world height of the board surface."""
    mark_center_world: tuple[float, float]
    """[m] x, y of the marked rectangle's centre (axis-aligned with the world)."""
    mark_size: tuple[float, float]
    """[m] x, y extent of the marked rectangle."""
    grid_shape: tuple[int, int]
    """(ny, nx) cells."""
    min_force: float
    max_tilt: float
    face_gap: float

    @property
    def marked_area(self) -> float:
        """[m^2]"""
        return self.mark_size[0] * self.mark_size[1]

    def cell_centers_world(self) -> np.ndarray:
        """(ny, nx, 3) [m] the cells' centres on the board surface."""
        ny, nx = self.grid_shape
        sx, sy = self.mark_size
        x = self.mark_center_world[0] - sx / 2 + (np.arange(nx) + 0.5) * sx / nx
        y = self.mark_center_world[1] - sy / 2 + (np.arange(ny) + 0.5) * sy / ny
        X, Y = np.meshgrid(x, y)
        return np.stack([X, Y, np.full_like(X, self.board_top_z)], axis=-1)


class WipeTask(Task):
    name = "wipe"
    description = "Board wiping: grasp the eraser and remove the marked region of the board."
    metric = "erased area / marked area (cells under the eraser's pressed bottom face)"
    config_type = WipeConfig

    def build(self, scene: mujoco.MjSpec, *, object: str | None = None, seed: int, randomize: bool = True
              ) -> TaskInstance:
        cfg: WipeConfig = self.config
        name, ocfg = self.object_config(object)
        if ocfg.kind != "box":
            raise ConfigError(f"task {self.name}", f"objects.{name}.kind", f"a wiping tool must be a box, not a {ocfg.kind}")
        sampler = Sampler(seed, randomize)
        table = add_table(scene, cfg.table)
        obj = add_free_object(scene, cfg, name, sampler)
        bx, by = sampler.jitter(cfg.board_xy, cfg.board_xy_jitter)
        mx, my = sampler.jitter((bx, by), cfg.mark_offset_jitter)
        size = (sampler.uniform(cfg.mark_size_x), sampler.uniform(cfg.mark_size_y))
        sx, sy, thick = cfg.board_size
        top = cfg.table.top_z + thick
        scene.worldbody.add_geom(name=BOARD_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx / 2, sy / 2, thick / 2],
                                 pos=[bx, by, cfg.table.top_z + thick / 2], rgba=[0.95, 0.95, 0.95, 1],
                                 friction=[0.4, 0.005, 0.0001])  # a smooth whiteboard
        add_marker(scene, MARK_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=(size[0] / 2, size[1] / 2, 0.0003),
                   pos=(mx, my, top + 0.0003), rgba=(0.1, 0.1, 0.15, 1))
        grid = (max(1, round(size[1] / cfg.cell_size)), max(1, round(size[0] / cfg.cell_size)))
        goal = WipeGoal(board_geom=BOARD_GEOM, board_top_z=top, mark_center_world=(mx, my), mark_size=size,
                        grid_shape=grid, min_force=cfg.min_force, max_tilt=cfg.max_tilt, face_gap=cfg.face_gap)
        top_z = max(object_top_z(obj), top)
        return TaskInstance(task=self.name, seed=seed, object=obj, object_body=OBJECT_BODY, object_joint=OBJECT_JOINT,
                            goal=goal, limits=safety_limits(cfg), table=table, fixture_geoms=(table.geom, BOARD_GEOM),
                            success_level=cfg.success_level,
                            hand_start_pos_world=hand_start(cfg, obj.pose_world[:2], top_z), tracker_type=WipeTracker)


class WipeTracker(TaskTracker):
    """Marks the cells under the pressed eraser face as erased."""

    def __init__(self, instance, model, *, hands=None):
        super().__init__(instance, model, hands=hands)
        goal: WipeGoal = instance.goal
        self.cells_world = goal.cell_centers_world().reshape(-1, 3)
        self.erased = np.zeros(goal.grid_shape, bool)
        """(ny, nx) erased cells, rows along world y, columns along world x."""
        self.board_mask = np.zeros(model.ngeom, bool)
        self.board_mask[self._id(mujoco.mjtObj.mjOBJ_GEOM, goal.board_geom)] = True
        self.half = np.asarray(instance.object.pieces[0].size, float)  # the eraser box's half sizes
        self.force = 0.0
        self.pressing = False

    def _update(self, model, data):
        goal: WipeGoal = self.instance.goal
        self.force = self.normal_force(model, data, self.object_geom_mask, self.board_mask)
        self.pressing = False
        if self.force < goal.min_force:
            return
        pos, quat = self.object_pose(data)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat)
        R = R.reshape(3, 3)
        k = int(np.argmax(np.abs(R[2])))  # the local axis closest to vertical names the bottom face
        normal = -np.sign(R[2, k]) * R[:, k]  # outward normal of the bottom face, pointing down
        if math.acos(min(1.0, -normal[2])) > goal.max_tilt:
            return
        centre = pos + normal * self.half[k]
        if centre[2] - goal.board_top_z > goal.face_gap:
            return
        self.pressing = True
        i, j = [a for a in range(3) if a != k]
        rel = self.cells_world - centre
        inside = (np.abs(rel @ R[:, i]) <= self.half[i]) & (np.abs(rel @ R[:, j]) <= self.half[j])
        self.erased |= inside.reshape(self.erased.shape)

    def completion(self) -> float:
        return float(self.erased.mean())

    @property
    def stage(self) -> str:
        if self.completion() >= 1.0:
            return "done"
        return "wiping" if self.pressing else "idle"

    def details(self) -> dict[str, float]:
        goal: WipeGoal = self.instance.goal
        return {"erased_cells": float(self.erased.sum()), "marked_cells": float(self.erased.size),
                "erased_area_m2": self.completion() * goal.marked_area, "force_n": self.force}

"""Drawer opening: grasp the handle and pull the drawer out of its cabinet.

The cabinet stands on the table at +x with its open front facing the operator (-x). The drawer is a tray with a
front panel and a handle (``bar`` or ``knob``) on a slide joint along world -x (positive = open), with viscous
damping and dry friction; its body frame sits at the handle's centre, so ``object_body`` (the drawer) is posed
at the handle. Completion = current opening / ``goal_displacement``, clipped to [0, 1] (pushing the drawer back
in lowers it).

Failure: the shared safety checks (the cabinet is a fixture: hands must not push into it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np
from pydantic import Field, model_validator

from t2r_toolkit.config import StrictModel
from t2r_toolkit.tasks.base import (
    TASK_PREFIX,
    Goal,
    ObjectParams,
    Range,
    Sampler,
    Task,
    TaskConfig,
    TaskInstance,
    add_table,
    hand_start,
    safety_limits,
)
from t2r_toolkit.tasks.objects import Piece, add_pieces
from t2r_toolkit.tasks.tracker import TaskTracker

CABINET_BODY = TASK_PREFIX + "cabinet"
DRAWER_BODY = TASK_PREFIX + "drawer"
DRAWER_JOINT = TASK_PREFIX + "drawer_slide"
_ALONG_Y = (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0)  # a cylinder's z axis along y
_ALONG_X = (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)  # ... along x


class HandleConfig(StrictModel):
    """A drawer handle: ``bar`` dims (radius, length, standoff), ``knob`` dims (radius, standoff) [m]."""

    kind: Literal["bar", "knob"]
    dims: tuple[float, ...]
    """standoff = distance from the front panel to the handle's centre."""
    friction: float = 1.0
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.72, 1.0)

    @model_validator(mode="after")
    def _check(self) -> HandleConfig:
        n = 3 if self.kind == "bar" else 2
        if len(self.dims) != n or min(self.dims) <= 0:
            raise ValueError(f"a {self.kind} handle takes {n} positive dims, got {list(self.dims)}")
        if self.dims[-1] <= self.dims[0]:
            raise ValueError("the standoff must exceed the handle radius")
        return self


class DrawerConfig(TaskConfig):
    objects: dict[str, HandleConfig] = Field(default_factory=lambda: {
        "bar": HandleConfig(kind="bar", dims=(0.007, 0.12, 0.035)),
        "knob": HandleConfig(kind="knob", dims=(0.016, 0.035)),
    })
    cabinet_xy: tuple[float, float] = (0.22, 0.0)
    """[m] nominal centre of the cabinet's footprint."""
    cabinet_xy_jitter: tuple[float, float] = (0.03, 0.05)
    cabinet_size: tuple[float, float, float] = (0.30, 0.36, 0.16)
    """[m] depth (x), width (y), height (z)."""
    wall: float = 0.012
    """[m] cabinet wall thickness."""
    drawer_mass: Range = (0.3, 0.7)
    """[kg] the drawer with its handle."""
    slide_damping: Range = (1.0, 4.0)
    """[N s/m] viscous damping of the slide."""
    slide_friction: Range = (0.3, 1.5)
    """[N] dry friction (frictionloss) of the slide: the drawer stays where it is left."""
    friction_scale: Range = (0.8, 1.2)
    goal_displacement: float = 0.10
    """[m] opening that scores 100 %."""
    max_opening: float = 0.20
    """[m] the slide's range; the drawer stops there."""

    @model_validator(mode="after")
    def _check(self) -> DrawerConfig:
        if not 0 < self.goal_displacement <= self.max_opening:
            raise ValueError("goal_displacement must be in (0, max_opening]")
        return self


@dataclass(frozen=True)
class DrawerGoal(Goal):
    joint: str
    goal_displacement: float
    """[m]"""
    max_opening: float
    """[m]"""
    axis_world: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    """Direction of opening."""


def handle_pieces(cfg: HandleConfig) -> tuple[Piece, ...]:
    """The handle in the drawer frame (origin at the handle centre, the front panel at x = +standoff)."""
    standoff = cfg.dims[-1]
    if cfg.kind == "bar":
        r, length, _ = cfg.dims
        post = (standoff / 2, 0.005, 0.005)
        y = length / 2 - 0.012
        return (Piece("cylinder", (r, length / 2), quat=_ALONG_Y),
                Piece("box", post, pos=(standoff / 2, y, 0.0)), Piece("box", post, pos=(standoff / 2, -y, 0.0)))
    r, _ = cfg.dims
    return (Piece("sphere", (r,)), Piece("cylinder", (0.4 * r, standoff / 2), pos=(standoff / 2, 0, 0), quat=_ALONG_X))


class DrawerTask(Task):
    name = "drawer"
    description = "Drawer opening: grasp the handle and pull the drawer open."
    metric = "drawer opening / goal displacement, capped at 1"
    config_type = DrawerConfig

    def build(self, scene: mujoco.MjSpec, *, object: str | None = None, seed: int, randomize: bool = True
              ) -> TaskInstance:
        cfg: DrawerConfig = self.config
        name, hcfg = self.object_config(object)
        sampler = Sampler(seed, randomize)
        table = add_table(scene, cfg.table)
        cx, cy = sampler.jitter(cfg.cabinet_xy, cfg.cabinet_xy_jitter)
        mass = sampler.uniform(cfg.drawer_mass)
        damping = sampler.uniform(cfg.slide_damping)
        frictionloss = sampler.uniform(cfg.slide_friction)
        friction = hcfg.friction * sampler.uniform(cfg.friction_scale)
        D, W, H = cfg.cabinet_size
        t, top = cfg.wall, cfg.table.top_z

        cabinet = scene.worldbody.add_body(name=CABINET_BODY, pos=[cx, cy, top])  # no joint: static
        walls = {  # name: (half size, centre) in the cabinet frame (origin on the table under its centre)
            "bottom": ((D / 2, W / 2, t / 2), (0, 0, t / 2)),
            "top": ((D / 2, W / 2, t / 2), (0, 0, H - t / 2)),
            "left": ((D / 2, t / 2, H / 2 - t), (0, W / 2 - t / 2, H / 2)),
            "right": ((D / 2, t / 2, H / 2 - t), (0, -W / 2 + t / 2, H / 2)),
            "back": ((t / 2, W / 2 - t, H / 2 - t), (D / 2 - t / 2, 0, H / 2)),
        }
        fixtures = [table.geom]
        for wall, (half, pos) in walls.items():
            gname = f"{CABINET_BODY}_{wall}"
            cabinet.add_geom(name=gname, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half), pos=list(pos),
                             rgba=[0.6, 0.5, 0.4, 1])
            fixtures.append(gname)

        # the drawer, a child of the cabinet: MuJoCo filters parent-child contacts, so it slides freely inside
        standoff, gap, panel = hcfg.dims[-1], 0.003, 0.015
        handle_local = np.array([-D / 2 - standoff, 0.0, H / 2])  # handle centre, cabinet frame
        drawer = cabinet.add_body(name=DRAWER_BODY, pos=handle_local.tolist())
        drawer.add_joint(name=DRAWER_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[-1, 0, 0],
                         range=[0.0, cfg.max_opening], damping=damping, frictionloss=frictionloss, armature=0.01)
        inner_w, inner_h = W / 2 - t - gap, H / 2 - t - gap  # half sizes of the opening minus the clearance
        depth = D - t - panel - 0.01
        x0 = standoff + panel  # the panel's inner face, drawer frame
        tray_h = inner_h - 0.01
        pieces = handle_pieces(hcfg) + (
            Piece("box", (panel / 2, inner_w, inner_h), pos=(standoff + panel / 2, 0, 0)),  # front panel
            Piece("box", (depth / 2, inner_w, 0.004), pos=(x0 + depth / 2, 0, -inner_h + 0.004)),  # floor
            Piece("box", (depth / 2, 0.004, tray_h), pos=(x0 + depth / 2, inner_w - 0.004, -0.01)),
            Piece("box", (depth / 2, 0.004, tray_h), pos=(x0 + depth / 2, -inner_w + 0.004, -0.01)),
            Piece("box", (0.004, inner_w, tray_h), pos=(x0 + depth - 0.004, 0, -0.01)),  # back
        )
        geoms = add_pieces(scene, drawer, pieces, name=TASK_PREFIX + name, mass=mass, friction=friction,
                           rgba=hcfg.rgba, condim=3)
        handle_world = np.array([cx, cy, top]) + handle_local
        obj = ObjectParams(name=name, kind=hcfg.kind, size=tuple(hcfg.dims), mass=mass, friction=friction,
                           pose_world=(*map(float, handle_world), 1.0, 0.0, 0.0, 0.0), geoms=geoms, pieces=pieces)
        goal = DrawerGoal(joint=DRAWER_JOINT, goal_displacement=cfg.goal_displacement, max_opening=cfg.max_opening)
        start_xy = (handle_world[0] - 0.10, handle_world[1])  # in front of the cabinet
        return TaskInstance(task=self.name, seed=seed, object=obj, object_body=DRAWER_BODY, object_joint=DRAWER_JOINT,
                            goal=goal, limits=safety_limits(cfg), table=table, fixture_geoms=tuple(fixtures),
                            success_level=cfg.success_level, hand_start_pos_world=hand_start(cfg, start_xy, top + H),
                            tracker_type=DrawerTracker)


class DrawerTracker(TaskTracker):
    """Reads the drawer's slide joint."""

    def __init__(self, instance, model, *, hands=None):
        super().__init__(instance, model, hands=hands)
        self._adr = model.jnt_qposadr[self.object_joint_id]
        self.displacement = 0.0
        """[m] current opening."""
        self.peak = 0.0

    def _update(self, model, data):
        self.displacement = float(data.qpos[self._adr])
        self.peak = max(self.peak, self.displacement)

    def completion(self) -> float:
        return float(np.clip(self.displacement / self.instance.goal.goal_displacement, 0.0, 1.0))

    @property
    def stage(self) -> str:
        if self.completion() >= 1.0:
            return "open"
        return "opening" if self.displacement > 0.005 else "closed"

    def details(self) -> dict[str, float]:
        return {"displacement_m": self.displacement, "peak_displacement_m": self.peak}

"""Drawer opening, scripted: reach to the handle, grasp it, pull the drawer open along its slide, let go.

The handle is a horizontal bar (across world y) or a knob on the drawer's front panel, facing the operator (-x).
Pad grasps (pinch, tripod) take the bar or the knob between the thumb pad below and the finger pads on top, the
hand pitched up in front of the panel (the pads close along an axis leaning 20-35 degrees back towards the
operator). With a large hand the wrist then comes down to the table top, which stops it: the grasp is then
shallower and the pull may slip (the attempt is retried). The pull follows the slide (world -x) 15-30 % past the goal opening, at a steady pace.

Not scripted: a power grasp (the bar, 14 mm thick and 35 mm in front of the panel, is too close to it for a
human hand to wrap: the proximal phalanges alone are longer than the gap), and a lateral pinch (the curled index
presses the panel).
"""

from __future__ import annotations

import math

import numpy as np

from t2r_toolkit.synth.grasping import plan_grasp, wrist_for
from t2r_toolkit.synth.scripts import Demonstrator, Script, Steps

UP = np.array([0.0, 0.0, 1.0])
OPEN = np.array([-1.0, 0.0, 0.0])
"""The drawer opens along world -x (towards the operator)."""


class DrawerScript(Script):
    task = "drawer"
    styles = ("pinch", "tripod")

    def __init__(self, inst, style, params, side, rng):
        super().__init__(inst, style, params, side, rng)
        obj = inst.object
        self.handle = np.asarray(obj.pose_world[:3], float)
        radius = obj.size[0]
        self.overshoot = float(rng.uniform(0.15, 0.3))
        """How far past the goal opening the person pulls (a fraction of the goal)."""
        self.shift = float(rng.uniform(-0.02, 0.02)) if obj.kind == "bar" else 0.0
        """[m] where along the bar the hand takes it."""
        point = self.handle + np.array([0.0, self.shift, 0.0])
        # the thumb pad under the handle, the finger pads on top, the hand pitched up in front of the panel (the
        # pads close along an axis leaning back towards the operator)
        self.plan = plan_grasp(params, side, self.style, 2 * radius)
        lean = float(rng.uniform(math.radians(20), math.radians(35)))
        axis = np.array([-math.sin(lean), 0.0, math.cos(lean)])
        self.T_grasp = wrist_for(self.plan, point, axis, np.array([1.0, 0.0, -1.0]))
        self.approach = np.array([-1.0, 0.0, 0.1]) / np.linalg.norm([-1.0, 0.0, 0.1])

    def _pre(self) -> np.ndarray:
        T_pre = self.T_grasp.copy()
        T_pre[:3, 3] += 0.07 * self.approach
        return T_pre

    def start(self) -> np.ndarray:
        """In front of the cabinet at about the pre-grasp height: the hand comes in level, under the cabinet's
        top edge."""
        T = self._pre()
        T[:3, 3] += np.array([-0.14, 0.0, 0.04]) + self.rng.uniform(-0.02, 0.02, 3)
        return T

    def run(self, human: Demonstrator) -> Steps:
        plan, T_grasp = self.plan, self.T_grasp
        T_pre = self._pre()
        yield from human.move(T_pre, 1.1, fingers=plan.style.preshape, phase="approach")
        yield from human.move(T_grasp, 0.7, phase="reach")
        yield from human.grasp(plan, squeeze=0.3)  # a pull needs a firm pinch
        human.assist = human.follow(rotation=False)  # on a retry: help a slipping pinch (see AssistConfig)
        pull = self.inst.goal.goal_displacement * (1.0 + self.overshoot)
        pull = min(pull, self.inst.goal.max_opening - 0.01)
        T_open = human.T.copy()
        T_open[:3, 3] += pull * OPEN
        yield from human.move(T_open, 1.4, phase="pull")
        yield from human.hold(0.2)
        yield from human.release(plan, 0.4)
        T_away = human.T.copy()
        T_away[:3, 3] += 0.07 * self.approach + np.array([-0.03, 0.0, 0.03])
        yield from human.move(T_away, 0.6, phase="retreat")
        yield from human.hold(0.4, phase="rest")

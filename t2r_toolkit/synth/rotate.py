"""Object rotation, scripted: grasp from above, lift, turn the object 180+ degrees about the vertical, set it down.

The person grasps with the pads from above (palm down, the fingers closing across the object: across two faces
of a cube, across a lying capsule's middle, a bottle by its neck) with the hand turned the other way first (the
"end-state comfort" of a planned twist), lifts the object clear of the table and turns the wrist about the
vertical through the object by ``195-210`` degrees in one smooth minimum-jerk twist, then sets it down and lets
go. The tracker counts only the rotation while the object is held off the table.

A real person would combine a forearm twist of ~150 degrees with a regrasp or some finger gaiting; the scripted
one turns its floating wrist through the whole angle (the recorded wrist pose shows it). On a retry, the weak
virtual controller (`t2r_toolkit.synth.assist`) helps a slipping object keep turning with the hand.

Not scripted: a lateral pinch (it opens to ~44 mm; the cube, cylinder and capsule are wider, and the bottle's neck
slips out of it).
"""

from __future__ import annotations

import math

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.synth.grasping import plan_grasp, wrist_for
from t2r_toolkit.synth.motion import rotation, transform
from t2r_toolkit.synth.pick import DOWN, UP, object_frame, snap_to_faces, top_grasp_target
from t2r_toolkit.synth.scripts import Demonstrator, Script, Steps


class RotateScript(Script):
    task = "rotate"
    styles = ("pinch", "tripod")
    palm_rest = True

    def __init__(self, inst, style, params, side, rng):
        super().__init__(inst, style, params, side, rng)
        if self.inst.goal.axis_frame != "world" or abs(self.inst.goal.axis[2]) < 0.99:
            raise T2RError("rotate: the scripted human turns objects about the vertical only (the task's "
                           "default axis); configure axis = (0, 0, 1) in the world frame")
        self.total = math.radians(float(rng.uniform(195.0, 210.0)))
        """[rad] how far the person turns the wrist (the goal is 180 degrees)."""
        self.direction = float(rng.choice([-1.0, 1.0]))
        self.lift = float(rng.uniform(0.05, 0.08))
        point, width, depth, axes = top_grasp_target(inst, self.style.name)
        T_obj = object_frame(inst)
        forward = rotation(UP, -self.direction * self.total / 2) @ np.array([1.0, 0.0, 0.0])
        if inst.object.kind == "capsule":  # across its middle: perpendicular to the long axis
            across = np.cross(UP, T_obj[:3, 2])
            across /= np.linalg.norm(across)
            forward = across if across @ forward >= 0 else -across
        else:
            forward = snap_to_faces(forward, axes)
        self.plan = plan_grasp(params, side, self.style, width, depth=depth)
        self.T_grasp = wrist_for(self.plan, point, forward, DOWN)

    def start(self) -> np.ndarray:
        start = np.asarray(self.inst.hand_start_pos_world, float) + self.rng.uniform(-0.03, 0.03, 3)
        return transform(self.T_grasp[:3, :3], start)

    def run(self, human: Demonstrator) -> Steps:
        plan, T_grasp = self.plan, self.T_grasp
        T_pre = T_grasp.copy()
        T_pre[2, 3] += 0.08
        yield from human.move(T_pre, 1.1, fingers=plan.style.preshape, phase="approach")
        yield from human.move(T_grasp, 0.7, phase="reach")
        yield from human.grasp(plan, squeeze=0.35)
        human.assist = human.follow()
        T_lift = human.T.copy()
        T_lift[2, 3] += self.lift
        yield from human.move(T_lift, 0.7, phase="lift")
        centre = human.object_pose()[:3, 3]
        yield from human.turn(centre, UP, self.direction * self.total, 3.5, phase="twist")
        yield from human.hold(0.2)
        T_down = human.T.copy()
        T_down[2, 3] -= self.lift - 0.004
        yield from human.move(T_down, 0.7, phase="place")
        yield from human.release(plan, 0.4)
        yield from human.palm_rest()
        T_up = human.T.copy()
        T_up[2, 3] += 0.07
        yield from human.move(T_up, 0.6, phase="retreat")
        yield from human.hold(0.3, phase="rest")

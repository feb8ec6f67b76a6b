"""Board wiping, scripted: grasp the eraser, lift it onto the board, rub the marked rectangle out, put it down.

The person takes the eraser from above across its width with the pads (tripod or pinch), lifts it, squares it up (a small twist undoing its yaw), brings it down on the near edge of the
mark and presses (the wrist a few millimetres below the touching height: the arm's stiffness gives a few
newtons), then rubs in a zigzag: one stroke across the mark (world y) per lane, the lanes (eraser lengths) side
by side along world x and overlapping, so every cell of the mark passes under the felt. Then it lifts the
eraser, sets it down beside the mark and lets go.

Keeping the eraser flat while rubbing is the skill a scripted hand lacks: a light pinch lets the eraser pivot
about the pinch axis when the board's friction drags its felt. While the eraser presses on the board the weak
virtual controller (`t2r_toolkit.synth.assist`) may help it stay flat (a bounded torque, only while the hand
touches it); how much it helped is in the metadata.

Not scripted: a power grasp with the palm on the eraser's top (from above, the thumb cannot oppose the fingers
across a 3 cm tall block, and the lift fails).
"""

from __future__ import annotations

import math

import numpy as np

from t2r_toolkit.synth.assist import AssistGoal
from t2r_toolkit.synth.grasping import plan_grasp, wrist_for
from t2r_toolkit.synth.motion import transform
from t2r_toolkit.synth.pick import DOWN, UP, object_frame
from t2r_toolkit.synth.scripts import Demonstrator, Script, Steps

GRASP_HEIGHT = 0.65
"""Where the pads take the eraser, as a fraction of its height from the felt (above the middle: the fingertips
stay clear of the board)."""
LANE_OVERLAP = 0.012
"""[m] neighbouring lanes overlap by this much, and the outer lanes reach this far past the mark's edges."""


class WipeScript(Script):
    task = "wipe"
    styles = ("tripod", "pinch")
    palm_rest = True
    needs_assist = True

    def __init__(self, inst, style, params, side, rng):
        super().__init__(inst, style, params, side, rng)
        T_obj = object_frame(inst)
        self.size = np.asarray(inst.object.size, float)  # eraser edges [m]: long (x), width (y), height (z)
        self.yaw = math.atan2(T_obj[1, 0], T_obj[0, 0])
        self.press = float(rng.uniform(0.003, 0.005))
        """[m] how far below the touching height the person aims the wrist while rubbing."""
        across = T_obj[:3, 1] if T_obj[0, 1] >= 0 else -T_obj[:3, 1]  # the eraser's width, pointing away
        point = T_obj[:3, 3] + UP * (GRASP_HEIGHT - 0.5) * self.size[2]
        self.plan = plan_grasp(params, side, self.style, self.size[1])
        self.T_grasp = wrist_for(self.plan, point, across, DOWN)

    def start(self) -> np.ndarray:
        start = np.asarray(self.inst.hand_start_pos_world, float) + self.rng.uniform(-0.03, 0.03, 3)
        return transform(self.T_grasp[:3, :3], start)

    # -- the rubbing pattern ---------------------------------------------------------------------------------
    def lanes(self) -> list[tuple[float, float, float]]:
        """(x, y_from, y_to) [m] of each stroke of the eraser's centre, in order (a zigzag)."""
        goal = self.inst.goal
        (mx, my), (sx, sy) = goal.mark_center_world, goal.mark_size
        L, W = self.size[0], self.size[1]
        n = max(1, math.ceil((sx + 2 * LANE_OVERLAP) / (L - LANE_OVERLAP)))
        first, last = mx - sx / 2 + L / 2 - LANE_OVERLAP, mx + sx / 2 - L / 2 + LANE_OVERLAP
        xs = [mx] if n == 1 else list(np.linspace(first, last, n))
        y0 = my - sy / 2 + W / 2 - LANE_OVERLAP
        y1 = my + sy / 2 - W / 2 + LANE_OVERLAP
        out = []
        for k, x in enumerate(xs):
            a, b = (y0, y1) if k % 2 == 0 else (y1, y0)
            out.append((float(x), float(a), float(b)))
        return out

    def _flat(self, human: Demonstrator) -> AssistGoal:
        """Help the eraser stay flat (its felt parallel to the board), turning with the hand about the vertical."""
        follow = human.follow()

        def target():
            T = follow.target()
            yaw = math.atan2(T[1, 0], T[0, 0])
            c, s = math.cos(yaw), math.sin(yaw)
            T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            return T

        return AssistGoal(target, position=False, rotation=True, name="flat")

    def _to(self, human: Demonstrator, point, seconds: float, phase: str) -> Steps:
        """Move the wrist so that the eraser's centre goes to ``point`` [m] (the person watches the eraser)."""
        T = human.T.copy()
        T[:3, 3] += np.asarray(point, float) - human.object_pose()[:3, 3]
        yield from human.move(T, seconds, phase=phase)

    def run(self, human: Demonstrator) -> Steps:
        plan, T_grasp = self.plan, self.T_grasp
        T_pre = T_grasp.copy()
        T_pre[2, 3] += 0.08
        yield from human.move(T_pre, 1.1, fingers=plan.style.preshape, phase="approach")
        yield from human.move(T_grasp, 0.7, phase="reach")
        yield from human.grasp(plan, squeeze=0.3)
        top = self.inst.goal.board_top_z
        half_h = self.size[2] / 2
        lanes = self.lanes()
        x, y_from, _ = lanes[0]
        above = top + half_h + 0.03
        T_lift = human.T.copy()
        T_lift[2, 3] += 0.05
        yield from human.move(T_lift, 0.6, phase="lift")
        centre = human.object_pose()[:3, 3]
        yaw = math.atan2(human.object_pose()[1, 0], human.object_pose()[0, 0])
        square = (-yaw + math.pi / 2) % math.pi - math.pi / 2  # the eraser is symmetric under a half turn
        yield from human.turn(centre, UP, square, 0.5, phase="square")
        yield from self._to(human, (x, y_from, above), 1.0, "carry")
        yield from self._to(human, (x, y_from, top + half_h), 0.6, "lower")
        human.assist = self._flat(human)
        T = human.T.copy()
        T[2, 3] -= self.press
        yield from human.move(T, 0.2, phase="press")
        for k, (x, a, b) in enumerate(lanes):
            if k:  # shift over to the next lane, still pressing
                T = human.T.copy()
                T[0, 3] += x - lanes[k - 1][0]
                yield from human.move(T, 0.35, phase="wipe")
            T = human.T.copy()
            T[1, 3] += b - a
            yield from human.move(T, 0.5 + 4.0 * abs(b - a), phase="wipe")
        human.assist = None
        T = human.T.copy()
        T[2, 3] += 0.04
        yield from human.move(T, 0.5, phase="lift")
        yield from human.move(T, 0.1)
        T[2, 3] -= 0.04 - self.press - 0.002
        yield from human.move(T, 0.5, phase="place")
        yield from human.release(plan, 0.4)
        yield from human.palm_rest()
        T = human.T.copy()
        T[2, 3] += 0.07
        yield from human.move(T, 0.6, phase="retreat")
        yield from human.hold(0.3, phase="rest")

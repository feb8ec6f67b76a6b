"""Pick-and-place, scripted: reach over the object, pre-shape, grasp, lift, carry to the target, set down, let go.

Grasps by style and object: pad grasps (pinch, tripod) come from above with the palm down, the fingers
closing across the object (across two faces of a cube; a bottle by its neck); a power grasp wraps an upright
cylinder, mug or bottle from the side (the hand's knuckle line vertical, like a handshake), low enough for the
thumb to wrap the side. A cube or a sphere is too short for that (the hand would hit the table). The approach comes in from a random direction up to ~25 degrees off
the vertical (or off the horizontal for a side grasp) and a random yaw about the vertical.
"""

from __future__ import annotations

import math

import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.synth.grasping import GraspPlan, plan_grasp, wrist_for
from t2r_toolkit.synth.motion import rotation, transform
from t2r_toolkit.synth.scripts import Demonstrator, Script, Steps

DOWN = np.array([0.0, 0.0, -1.0])
UP = np.array([0.0, 0.0, 1.0])
SIDE_GRASP_HEIGHT = 0.034
"""[m at hand scale 1] height above the table of a side power grasp's axis point: the palm's little-finger edge
then clears the table by ~5 mm."""
PALM_PRESS = 0.01
"""[m] after a power grasp closes, the arm moves the palm this far onto the object (to seat it in the palm)."""
POWER_KINDS = ("cylinder",)
"""Objects the side power grasp is scripted for. Measured and left out: the mug (its handle, wherever the yaw puts
it, meets the fingers) and the bottle (light and tall, it tips over before the fingers close)."""
MIN_SIDE_GRASP_HEIGHT = 0.08
"""[m] an object must be this tall for the side power grasp (the knuckle line is ~8 cm long)."""


def object_frame(inst) -> np.ndarray:
    """T_world_obj (4, 4) of a free object's initial pose."""
    from t2r_toolkit.synth.motion import pose_to_matrix

    return pose_to_matrix(np.asarray(inst.object.pose_world, float))


def top_grasp_target(inst, style_name: str) -> tuple[np.ndarray, float, float, np.ndarray | None]:
    """(grasp point (3,), width across the grasp [m], depth below the palm [m], box axes (3, 3) or None) of a
    grasp from above."""
    obj, T = inst.object, object_frame(inst)
    kind, size = obj.kind, obj.size
    centre = T[:3, 3].copy()
    if kind == "box":
        return centre, size[0], size[2], T[:3, :3]
    if kind == "bottle":  # by the neck, from above; a power grasp would take it from the side
        r, h = size
        point = centre + np.array([0.0, 0.0, 0.38 * h])  # the neck's middle (the neck spans 0.82-1.0 h)
        return point, 2 * 0.38 * r, 0.1 * h, None
    if kind in ("cylinder", "mug"):
        r, h = size
        return centre + np.array([0.0, 0.0, 0.2 * h]), 2 * r, h, None
    if kind == "sphere":
        return centre, 2 * size[0], 2 * size[0], None
    if kind == "capsule":  # lying: across its middle
        return centre, 2 * size[0], 2 * size[0], None
    raise T2RError(f"pick: no top grasp for an object of kind {kind!r}")


def snap_to_faces(direction: np.ndarray, axes: np.ndarray | None) -> np.ndarray:
    """The horizontal face normal of a box closest to ``direction`` (unchanged for round objects)."""
    if axes is None:
        return direction
    cands = [s * axes[:, i] for i in range(3) for s in (1.0, -1.0) if abs(axes[2, i]) < 0.5]
    best = max(cands, key=lambda v: v @ direction)
    best = best - UP * (best @ UP)
    return best / np.linalg.norm(best)


class PickScript(Script):
    task = "pick"
    styles = ("pinch", "tripod", "power")
    palm_rest = True

    def __init__(self, inst, style, params, side, rng):
        super().__init__(inst, style, params, side, rng)
        self.yaw = float(rng.uniform(-0.35, 0.35))
        """[rad] the approach's yaw about the vertical (the person's choice of where to put the thumb)."""
        self.tilt = float(rng.uniform(0.0, math.radians(25)))
        self.tilt_dir = float(rng.uniform(-math.pi, math.pi))
        self.lift = float(rng.uniform(0.08, 0.12))
        self.side_grasp = self.style.palm
        self.plan, self.T_grasp, self.approach_dir = self._plan()

    def _plan(self) -> tuple[GraspPlan, np.ndarray, np.ndarray]:
        inst, obj = self.inst, self.inst.object
        forward = rotation(UP, self.yaw) @ np.array([1.0, 0.0, 0.0])
        if self.side_grasp:  # a handshake: the knuckle line vertical, the palm facing the object from its right
            T_obj = object_frame(inst)
            if obj.kind not in POWER_KINDS:
                why = ("is too short for the hand's width" if obj.size[-1] < MIN_SIDE_GRASP_HEIGHT else
                       "is not among them (its scripted grasp fails: see docs/synthetic-demonstrator.md)")
                raise T2RError(f"pick: the scripted power grasp wraps an upright {', '.join(POWER_KINDS)} from the "
                               f"side; a {obj.name} {why}: choose --object cylinder, or a pad grasp (pinch, tripod)")
            palm = rotation(UP, self.yaw) @ np.array([0.0, self.sign, 0.0])
            # as low as the hand's little-finger edge allows: the thumb wraps the side, not the top
            r, _ = obj.size
            point = T_obj[:3, 3].copy()
            point[2] = inst.table.top_z + SIDE_GRASP_HEIGHT * self.params.scale
            width = 2 * r
            plan = plan_grasp(self.params, self.side, self.style, width)
            T = wrist_for(plan, point, self.sign * UP, palm)
            away = -palm
        else:
            point, width, depth, axes = top_grasp_target(inst, self.style.name)
            plan = plan_grasp(self.params, self.side, self.style, width, depth=depth)
            if self.style.palm:  # power from above: the knuckle line across the object, palm on its top
                axis = snap_to_faces(rotation(UP, self.yaw) @ np.array([0.0, 1.0, 0.0]), axes)
                T = wrist_for(plan, point, axis, DOWN)
            else:
                T = wrist_for(plan, point, snap_to_faces(forward, axes), DOWN)
            away = UP
        if self.side_grasp:  # back off sideways and a little up
            approach = away + 0.4 * UP
        else:  # back off upwards, tilted
            approach = rotation(rotation(UP, self.tilt_dir) @ np.array([1.0, 0.0, 0.0]), self.tilt) @ away
        return plan, T, approach / np.linalg.norm(approach)

    def _offset(self, T: np.ndarray, d) -> np.ndarray:
        out = T.copy()
        out[:3, 3] += d
        return out

    def start(self) -> np.ndarray:
        start = np.asarray(self.inst.hand_start_pos_world, float) + self.rng.uniform(-0.03, 0.03, 3)
        return transform(self.T_grasp[:3, :3], start)

    def run(self, human: Demonstrator) -> Steps:
        plan, T_grasp = self.plan, self.T_grasp
        T_pre = self._offset(T_grasp, 0.08 * self.approach_dir)
        yield from human.move(T_pre, 1.1, fingers=plan.style.preshape, phase="approach")
        yield from human.move(T_grasp, 0.7, phase="reach")
        yield from human.grasp(plan)
        if self.side_grasp:  # seat the object in the palm: the arm presses the palm onto it
            T_seat = self._offset(human.T, PALM_PRESS * human.T[:3, 0])
            yield from human.move(T_seat, 0.3, phase="grasp")
        human.assist = human.follow()
        T_lift = self._offset(human.T, [0.0, 0.0, self.lift])
        yield from human.move(T_lift, 0.8, phase="lift")
        # carry: the person watches the object and moves it over the target centre
        goal = np.asarray(self.inst.goal.target_pos_world, float)
        obj = human.object_pose()[:3, 3]
        T_over = self._offset(T_lift, [goal[0] - obj[0], goal[1] - obj[1], 0.0])
        yield from human.move(T_over, 1.1, phase="carry")
        obj = human.object_pose()[:3, 3]
        drop = obj[2] - self.inst.object.pose_world[2] - 0.003  # set it down 3 mm above where it rests
        yield from human.move(self._offset(human.T, [goal[0] - obj[0], goal[1] - obj[1], -drop]), 0.9,
                              phase="place")
        yield from human.hold(0.15)
        yield from human.release(plan, 0.4)
        yield from human.palm_rest()
        yield from human.move(self._offset(human.T, 0.08 * self.approach_dir), 0.6, phase="retreat")
        yield from human.hold(0.4, phase="rest")

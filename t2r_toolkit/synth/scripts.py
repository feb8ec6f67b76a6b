"""The scripted human: task scripts and the body they drive.

A `Script` is a task's demonstration as a generator: it sets the wrist target, finger targets and assistance
goal on a `Demonstrator` and yields once per control step; the runner steps the physics between yields (the
runner owns the loop). The `Demonstrator`'s primitives are the phases every script strings together:

    def run(self, human):
        yield from human.move(T_above, 1.0, fingers=plan.style.preshape)   # approach and pre-shape
        yield from human.move(T_grasp, 0.8)
        yield from human.grasp(plan)                                        # GraspCloser until the pads touch
        human.assist = human.follow()                                       # help the object move with the hand
        yield from human.move(T_lifted, 0.8)
        yield from human.release(0.4)
        yield from human.move(T_away, 0.6)

Motion durations [s] are at ``speed = 1``; the demonstrator divides them by its speed and varies each by the
config's ``timing_jitter``. Wrist motions are minimum-jerk segments (`t2r_toolkit.synth.motion`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from typing import ClassVar

import mujoco
import numpy as np

from t2r_toolkit.errors import UnknownNameError
from t2r_toolkit.synth.assist import AssistGoal
from t2r_toolkit.synth.behaviour import RestingFinger, TouchPlan
from t2r_toolkit.synth.grasping import GraspPlan
from t2r_toolkit.synth.human import FINGERS, GRASPS, GloveReader, GraspCloser, HumanHand, HumanHandParams
from t2r_toolkit.synth.motion import interpolate, min_jerk, rotation
from t2r_toolkit.tasks import TaskInstance

Steps = Iterator[None]
_FINGER_OF_BODY = np.array([5, 0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4])
"""`HumanHand.body_ids` order (palm, thumb metacarpal..distal, index..little proximal..distal) -> finger."""
_DISTAL = np.array([3, 6, 9, 12, 15])
"""The distal phalanges in `HumanHand.body_ids`, thumb..little."""
STALL_FORCE = 4.0
"""[N] a closing finger stops advancing when all its segments together press this hard on the object."""
PALM_REST_TILT = np.radians(30.0)
"""[rad] a resting palm comes down with its little-finger edge first: laid flat, the scripted hand's thenar (the
thumb's metacarpal, which carries no taxel) met the object before the palm."""
PALM_REST_AT = (0.35, 0.5)
"""Where on the palm the object is aimed at: (towards the little finger, fraction of the palm width from the
midline; along the palm, fraction of the wrist -> middle-knuckle length)."""
PALM_REST_HAND = np.r_[-0.2, -0.38, -0.12, -0.2, np.zeros(16)]
"""[rad] the hand laid on the object: fingers straight, the thumb drawn back and its tip bent up (each joint 0.05
rad inside its limit): a straight thumb hangs below the palm and met the table first."""


class Demonstrator:
    """The simulated person's commands in a running scene, and the primitives that change them."""

    def __init__(self, hand: HumanHand, reader: GloveReader, model: mujoco.MjModel, data: mujoco.MjData,
                 object_body: int, *, T_start: np.ndarray, q_start: np.ndarray, dt: float, speed: float,
                 timing_jitter: float, rng: np.random.Generator, plan: TouchPlan | None = None):
        self.hand, self.reader, self.model, self.data = hand, reader, model, data
        self.object_body = object_body
        self.dt, self.speed, self.timing_jitter, self.rng = dt, speed, timing_jitter, rng
        self.T = np.array(T_start, float)
        """(4, 4) the wrist (operator frame) target, T_world_wrist."""
        self.q = np.array(q_start, float)
        """(20,) finger joint targets [rad]."""
        self.assist: AssistGoal | None = None
        """What the virtual controller helps with now (None: no help)."""
        self.closer: GraspCloser | None = None
        self.phase = "rest"
        """The phase name (logged per control step)."""
        self.missed: list[str] = []
        """The style's fingers that never touched the object in the last grasp (the grasp was not that style)."""
        self.palm_touched = False
        """Whether the palm pressed on the object while a grasp held it."""
        self._touched = np.zeros(len(FINGERS), bool)
        self.plan = TouchPlan() if plan is None else plan
        """The person's own ways of touching in this demonstration (`t2r_toolkit.synth.behaviour`)."""
        self.resting = (RestingFinger(model, hand, self.plan.resting_finger, self.plan.resting_gap_m, object_body)
                        if self.plan.resting_finger else None)
        self.palm_log: dict | None = None
        """What the palm rest did (None: there was none)."""

    # -- state ------------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.data.time)

    def object_pose(self) -> np.ndarray:
        """T_world_obj (4, 4) of the manipulated body now."""
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self.object_body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self.object_body]
        return T

    def wrist_pose(self) -> np.ndarray:
        """T_world_wrist (4, 4) of the hand now (its palm body, which is the operator frame)."""
        b = self.hand.palm_body_id
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[b].reshape(3, 3)
        T[:3, 3] = self.data.xpos[b]
        return T

    def duration(self, seconds: float) -> float:
        """A scripted duration at this person's speed, with a little timing variation."""
        j = self.rng.uniform(-self.timing_jitter, self.timing_jitter) if self.timing_jitter else 0.0
        return max(self.dt, seconds * (1.0 + j) / self.speed)

    # -- primitives (generators: one yield per control step) -------------------------------------------
    def _fingers(self) -> None:
        if self.closer is not None:
            # a finger stops when its tip touches the object (not the table or the board it slides along) ...
            on_object = self.object_forces()
            tips = on_object[_DISTAL]
            # ... or presses hard with any segment on anything (a wrapping thumb meets the object with its base
            # first and would otherwise keep pushing until it reaches its closed posture)
            self.palm_touched |= bool(on_object[0] >= self.closer.touch)
            self._touched |= np.bincount(_FINGER_OF_BODY, weights=on_object, minlength=6)[:5] >= self.closer.touch
            body = self.reader.body_forces(self.data)
            body[:2] = 0.0  # the palm and the thenar eminence (thumb metacarpal) are meant to bear on the object
            whole = np.bincount(_FINGER_OF_BODY, weights=body, minlength=6)[: len(tips)]
            tips = np.where(whole >= STALL_FORCE, np.maximum(tips, self.closer.touch), tips)
            self.q = self.closer.update(tips, self.dt)
            if self.resting is not None:
                k = FINGERS.index(self.resting.finger)
                touching = bool(np.bincount(_FINGER_OF_BODY, weights=on_object, minlength=6)[k] > 0)
                self.q = self.resting.update(self.q, self.data, touching, self.dt)

    def move(self, T_goal: np.ndarray, seconds: float, *, fingers: np.ndarray | None = None,
             phase: str | None = None, exact: bool = False) -> Steps:
        """Minimum-jerk wrist motion to ``T_goal`` (and the fingers to ``fingers``, if given, which ends any
        grasp) over ``seconds`` (``exact``: no speed or jitter applied)."""
        self.phase = phase or self.phase
        T0, q0 = self.T.copy(), self.q.copy()
        if fingers is not None:
            self.closer = None
        n = max(1, round((seconds if exact else self.duration(seconds)) / self.dt))
        for k in range(1, n + 1):
            s = min_jerk(k / n)
            self.T = interpolate(T0, T_goal, s)
            if fingers is not None:
                self.q = q0 + s * (np.asarray(fingers) - q0)
            self._fingers()
            yield

    def turn(self, centre, axis, angle: float, seconds: float, *, phase: str | None = None) -> Steps:
        """Minimum-jerk rotation of the wrist by ``angle`` [rad] (any size: no shortest-arc flip) about the
        world line through ``centre`` [m] along ``axis`` (a twist of the forearm turning what the hand holds)."""
        self.phase = phase or self.phase
        T0 = self.T.copy()
        c = np.asarray(centre, float)
        n = max(1, round(self.duration(seconds) / self.dt))
        for k in range(1, n + 1):
            R = rotation(axis, min_jerk(k / n) * angle)
            T = T0.copy()
            T[:3, :3] = R @ T0[:3, :3]
            T[:3, 3] = c + R @ (T0[:3, 3] - c)
            self.T = T
            self._fingers()
            yield

    def hold(self, seconds: float, *, phase: str | None = None) -> Steps:
        """Keep the current targets (a grasp keeps squeezing)."""
        self.phase = phase or self.phase
        for _ in range(max(1, round(self.duration(seconds) / self.dt))):
            self._fingers()
            yield

    def grasp(self, plan: GraspPlan, *, speed: float = 1.2, squeeze: float = 0.15, settle: float = 0.25,
              timeout: float = 2.5) -> Steps:
        """Close ``plan.style`` with a `GraspCloser` until every finger touches and squeezes ``squeeze`` (in
        closing fraction) further, then settle."""
        self.phase = "grasp"
        self.closer = GraspCloser(plan.style, speed=speed * self.speed, squeeze=squeeze)
        self._touched = np.zeros(len(FINGERS), bool)
        for _ in range(max(1, round(timeout / self.dt))):
            self._fingers()
            yield
            if self.closer.done:
                break
        yield from self.hold(settle)
        self.missed = [f for f, m, t in zip(FINGERS, plan.style.finger_mask, self._touched) if m and not t]

    def release(self, plan: GraspPlan, seconds: float = 0.4) -> Steps:
        """Open the fingers back to the plan's preshape; any assistance ends."""
        self.assist = None
        yield from self.move(self.T, seconds, fingers=plan.style.preshape, phase="release")

    def palm_rest(self, *, max_travel: float = 0.1, speed: float = 0.03, clearance: float = 0.08) -> Steps:
        """If the plan has one: lay the heel of the open hand on the object (which the hand has let go of) for a
        moment, then lift it 5 cm. The hand rises 6 cm clear of the object, opens flat (the thumb drawn back),
        moves over the object (``clearance`` [m] above its centre, palm down with its little-finger edge
        `PALM_REST_TILT` lower) and comes straight down at ``speed`` [m/s] until the palm (or the thenar)
        presses on the object with the plan's force; it stops short when any other part of the hand presses on
        anything (the table, the board) with twice that, or after ``max_travel`` [m]."""
        if not self.plan.palm_rest:
            return
        force, seconds = self.plan.palm_force_n, self.plan.palm_seconds
        self.phase = "palm rest"
        self.closer = None
        up = self.T.copy()
        up[2, 3] += 0.06
        yield from self.move(up, 0.4, phase="palm rest")
        yield from self.move(self.T, 0.3, fingers=self.hand.clip(PALM_REST_HAND))
        p, sign = self.hand.params, (1.0 if self.hand.side == "right" else -1.0)
        local = p.scale * np.array([p.palm_palmar_offset + p.palm_thickness / 2,
                                    -sign * PALM_REST_AT[0] * p.palm_width, PALM_REST_AT[1] * p.mcp[1][2]])
        R = self.T[:3, :3]
        down = np.array([0.0, 0.0, -1.0])
        axis = np.cross(R[:, 0], down)
        n = float(np.linalg.norm(axis))
        R = (rotation(axis / n, float(np.arctan2(n, R[:, 0] @ down))) @ R) if n > 1e-9 else R
        R = R @ rotation(np.array([0.0, 0.0, 1.0]), sign * PALM_REST_TILT)  # the palm normal towards the thumb
        above = self.data.xpos[self.object_body] + np.array([0.0, 0.0, clearance])
        T_over = np.eye(4)
        T_over[:3, :3], T_over[:3, 3] = R, above - R @ local
        yield from self.move(T_over, 0.6)
        travelled, f, other = 0.0, np.zeros(len(_FINGER_OF_BODY)), 0.0
        while travelled < max_travel:
            T = self.T.copy()
            T[2, 3] -= speed * self.dt
            self.T = T
            travelled += speed * self.dt
            yield
            f = self.object_forces()
            anything = self.reader.body_forces(self.data)  # the hand on anything but itself
            other = float(max(anything[2:].max(), anything[:2].sum() - f[:2].sum()))
            if f[0] + f[1] >= force or other >= 2 * force:
                break
        self.palm_log = {"palm_force_n": round(float(f[0]), 3), "thenar_force_n": round(float(f[1]), 3),
                         "other_force_n": round(other, 3), "descent_mm": round(1000 * travelled, 1),
                         "touched": bool(f[0] + f[1] >= force)}
        yield from self.hold(seconds)
        T = self.T.copy()
        T[2, 3] += 0.05
        yield from self.move(T, 0.4, phase="retreat")

    def touch_summary(self) -> dict:
        """The plan and what came of it, for the demonstration's metadata (``human_touch.behaviour``)."""
        out = self.plan.as_metadata()
        if self.resting is not None:
            out["resting"] = self.resting.summary()
        if self.palm_log is not None:
            out["palm"] = self.palm_log
        return out

    def object_forces(self) -> np.ndarray:
        """(16,) [N] contact normal force of the manipulated body on each hand body (``hand.body_ids`` order)."""
        _, force, row, other = self.reader.contacts(self.data, objects_only=True)
        on = self.model.geom_bodyid[other] == self.object_body
        return np.bincount(row[on], weights=force[on], minlength=len(_FINGER_OF_BODY))

    def touching(self) -> bool:
        """Whether any part of the hand touches the manipulated body."""
        other = self.reader.contacts(self.data, objects_only=True)[3]
        return bool(np.any(self.model.geom_bodyid[other] == self.object_body))

    def follow(self, *, position: bool = True, rotation: bool = True) -> AssistGoal:
        """An assistance goal: the object moves rigidly with the hand from now on (its grasp-time offset)."""
        T_wrist_obj = np.linalg.inv(self.wrist_pose()) @ self.object_pose()
        return AssistGoal(lambda: self.wrist_pose() @ T_wrist_obj, position=position, rotation=rotation)


class Script(ABC):
    """A task's scripted demonstration for one scene, person, style and speed."""

    task: ClassVar[str]
    styles: ClassVar[tuple[str, ...]]
    """The grasp styles this script can demonstrate with (the first is the default)."""
    needs_assist: ClassVar[bool] = False
    """Whether the script relies on the virtual controller from its first attempt (see `AssistConfig`)."""
    palm_rest: ClassVar[bool] = False
    """Whether the script lays the palm on the object after letting go when the touch plan says so
    (`Demonstrator.palm_rest`)."""

    def __init__(self, inst: TaskInstance, style: str, params: HumanHandParams, side: str,
                 rng: np.random.Generator):
        if style not in self.styles:
            raise UnknownNameError(f"grasp style for task {self.task!r}", style, list(self.styles))
        self.inst, self.style, self.params, self.side, self.rng = inst, GRASPS[style], params, side, rng
        self.sign = 1.0 if side == "right" else -1.0
        """+1 for a right hand, -1 for a left one: mirrors world y in the approach directions."""

    @abstractmethod
    def start(self) -> np.ndarray:
        """T_world_wrist (4, 4) where the hand rests at t = 0 (open, touching nothing)."""

    @abstractmethod
    def run(self, human: Demonstrator) -> Steps:
        """The demonstration after the rest: approach, pre-shape, grasp, task motion, release, retreat."""

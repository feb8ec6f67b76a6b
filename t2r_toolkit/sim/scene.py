"""Scene assembly: a world (table, task objects) with robot hands attached on floating bases.

Every stage that simulates (contact reconstruction, the synthetic demonstrator, the RL teacher, the live
loop) builds its MuJoCo model here, so physics options are the same everywhere:

    scene = new_scene()                         # MjSpec with the toolkit's physics options
    task_instance = task.build(scene, ...)      # adds the table and the task's objects
    attach_hand(scene, spec, prefix="leap/", touch=task_instance.object_body)
    model = scene.compile()
    hand = HandModel(spec, model, prefix="leap/")
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from t2r_toolkit.hands.model import BaseMode, hand_mjspec
from t2r_toolkit.hands.spec import HandSpec


@dataclass(frozen=True)
class Physics:
    """Physics options shared by every scene."""

    timestep: float = 0.002
    """[s] physics step; control runs at a multiple of it."""
    integrator: int = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    """Implicit in velocity: stable with stiff position actuators on light finger links."""
    cone: int = mujoco.mjtCone.mjCONE_ELLIPTIC
    """Elliptic friction cones grip more realistically than pyramidal ones for pinches."""
    impratio: float = 10.0
    """Stiffer friction than normal constraints: objects do not creep out of a grasp."""
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)


def new_scene(physics: Physics = Physics()) -> mujoco.MjSpec:
    """An empty scene with the toolkit's physics options (world frame: z up, metres)."""
    scene = mujoco.MjSpec()
    scene.option.timestep = physics.timestep
    scene.option.integrator = physics.integrator
    scene.option.cone = physics.cone
    scene.option.impratio = physics.impratio
    scene.option.gravity = physics.gravity
    scene.visual.global_.offwidth = 640
    scene.visual.global_.offheight = 480
    return scene


def attach_hand(
    scene: mujoco.MjSpec,
    spec: HandSpec,
    *,
    prefix: str,
    pos=(0.0, 0.0, 0.0),
    quat=(1.0, 0.0, 0.0, 0.0),
    base: BaseMode = "floating",
    touch: str | None = None,
) -> str:
    """Attach ``spec``'s hand into ``scene`` under ``prefix`` at the pose (pos, quat wxyz) of its root body.

    ``touch``: a body name of the scene (the manipulated object); when given, the hand's region sensors count
    only contacts with that body, so self-contact (a thumb on the palm) never lights a region.
    Returns the prefix, for `HandModel(spec, model, prefix=...)`.
    """
    hand = hand_mjspec(spec, base=base, exclude_rest_overlaps=True)  # the physics: see hand_mjspec
    if touch is not None:
        for sensor in hand.sensors:
            if sensor.type == mujoco.mjtSensor.mjSENS_CONTACT:
                sensor.reftype = mujoco.mjtObj.mjOBJ_BODY
                sensor.refname = touch
    hand.option.integrator = scene.option.integrator  # the scene's physics wins; no attach conflict
    frame = scene.worldbody.add_frame(pos=list(pos), quat=list(quat))
    scene.attach(hand, prefix=prefix, frame=frame)
    return prefix

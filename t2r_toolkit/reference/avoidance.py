"""The IK model's collision avoidance: which geom pairs the velocity-damper rows keep apart, and how far.

Contact bits select the pairs (`ContactAvoidanceLimit` runs MuJoCo's own collision pipeline): different fingers,
finger and palm, the hand and the object, the hand and the scene's fixtures. Pairs that touch in the rest pose are
the model's design (overlapping boxes) and are not avoided.
"""

from __future__ import annotations

import logging

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.reference.collision import CollisionGroups, refresh_body_collision
from t2r_toolkit.reference.limits import ContactAvoidanceLimit
from t2r_toolkit.reference.options import RetargetOptions

log = logging.getLogger(__name__)

PALM_BIT, FIXTURE_BIT, OBJECT_BIT = 1 << 0, 1 << 29, 1 << 30
"""Contact bits of the IK model: palm, fixtures, object; finger i gets bit 1 << (i + 1)."""
MAX_FINGERS = 28


def avoidance_limit(model: mujoco.MjModel, groups: CollisionGroups, opt: RetargetOptions, q_rest: np.ndarray, *,
                    object_geoms: list[int], fixture_geoms: list[int], name: str
                    ) -> ContactAvoidanceLimit | None:
    """Set the contact bits, margins and friction of the IK ``model`` (in place) and build its avoidance limit, which
    ignores the geom pairs that touch at ``q_rest``; None without any pair to avoid. The object keeps
    ``object_min_distance_m`` (with contact targets, pushed back out to it: the tracked object moves between
    frames); the fixtures' clearance is in their grown geoms (`t2r_toolkit.reference.fixtures`)."""
    if not opt.collision and not object_geoms and not fixture_geoms:
        model.geom_contype[:] = 0
        model.geom_conaffinity[:] = 0
        return None
    fingers = list(groups.fingers.values())
    if len(fingers) > MAX_FINGERS:
        raise T2RError(f"{name}: collision avoidance supports up to {MAX_FINGERS} fingers, the hand has {len(fingers)}")
    bits = [1 << (i + 1) for i in range(len(fingers))]
    all_fingers = sum(bits)
    contype = np.zeros(model.ngeom, int)
    conaff = np.zeros(model.ngeom, int)
    obj = OBJECT_BIT if object_geoms else 0
    fixture = FIXTURE_BIT if fixture_geoms else 0
    for bit, geoms in zip(bits, fingers):
        contype[list(geoms)] = bit
        conaff[list(geoms)] = ((all_fingers & ~bit) | PALM_BIT if opt.collision else 0) | obj | fixture
    palm = list(groups.palm)
    contype[palm] = PALM_BIT
    conaff[palm] = (all_fingers if opt.collision else 0) | obj | fixture
    contype[object_geoms] = OBJECT_BIT
    conaff[object_geoms] = all_fingers | PALM_BIT
    contype[fixture_geoms] = FIXTURE_BIT
    conaff[fixture_geoms] = all_fingers | PALM_BIT
    model.geom_contype[:] = contype
    model.geom_conaffinity[:] = conaff
    refresh_body_collision(model)
    # contacts of the rest pose are the model's design (overlapping boxes), not collisions to avoid
    model.geom_margin[:] = 0.0
    data = mujoco.MjData(model)
    data.qpos[:] = q_rest
    data.mocap_pos[:] = 1e3  # the object and the fixtures out of the way
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    ignore = {tuple(sorted(map(int, data.contact.geom[c]))) for c in range(data.ncon) if data.contact.dist[c] < 0}
    if ignore:
        log.debug("%s: %d geom pairs touch at rest and are not avoided", name, len(ignore))
    model.geom_margin[:] = np.where(contype > 0, 0.5 * opt.collision_detection_m, 0.0)
    model.geom_condim[:] = 1  # frictionless: one constraint row per contact, its normal (see ContactAvoidanceLimit)
    refresh_body_collision(model)
    min_distance = np.full(model.ngeom, opt.collision_min_distance_m)
    min_distance[object_geoms] = opt.object_min_distance_m
    push = np.zeros(model.ngeom, bool)
    push[object_geoms] = opt.contact_targets
    limit = ContactAvoidanceLimit(model, gain=opt.collision_gain, detection=opt.collision_detection_m,
                                  min_distance=min_distance, ignore=ignore, push=push)
    return limit


def link_geoms(model: mujoco.MjModel, body: int) -> np.ndarray:
    """The avoided geoms (contact bits set) of the moving link ``body`` is welded to and the bodies below it: a
    finger's last link, whose pad a contact target puts into the object (a URDF's tip frame often sits on a fixed
    child link without geoms: Shadow's ``fftip``)."""
    body = int(model.body_weldid[body])
    below = np.zeros(model.nbody, bool)
    below[body] = True
    for b in range(body + 1, model.nbody):  # MuJoCo numbers a body after its parent
        below[b] = below[model.body_parentid[b]]
    return np.array([g for g in range(model.ngeom) if below[model.geom_bodyid[g]] and model.geom_contype[g]], int)

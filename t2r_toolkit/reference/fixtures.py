"""The scene's fixtures in the kinematic reference: the table (a board, a cabinet) that the whole hand keeps clear of.

Scaling the human's keypoints about the wrist to a larger robot hand puts the robot's fingertips below the table
wherever the human's rest on it or near it (the synthetic pick: the human's middle fingertip 0-8 mm above the table,
LEAP's target 30 mm below it). A position-controlled hand sent there presses the pad onto the table, friction holds
it, and the floating base, held up by that finger 15-25 mm above its own target, presses it in with its gain
(2000 N/m: 40-50 N, 5 mm into the table). `Fixtures` gives the IK the fixtures grown by a clearance, so that its
collision rows keep every hand geom that far from them, and moves fingertip targets that lie inside that margin out
of it (the IK then need not trade the keypoint cost against the rows).

    fixtures = Fixtures(geometry.fixtures(), clearance=0.012)
    fixtures.add_to(mj)                                  # the grown geoms as the IK model's body ``t2r_fixtures``
    targets = fixtures.push_out(targets_world, wrist_world)
"""

from __future__ import annotations

import logging

import mujoco
import numpy as np

from t2r_toolkit.reference.surface import ObjectSurface, add_object
from t2r_toolkit.sim.objects import FIXTURE_BODY

log = logging.getLogger(__name__)

G = mujoco.mjtGeom
GROWN_SIZE = {G.mjGEOM_BOX: (0, 1, 2), G.mjGEOM_SPHERE: (0,), G.mjGEOM_CAPSULE: (0,), G.mjGEOM_CYLINDER: (0, 1),
              G.mjGEOM_ELLIPSOID: (0, 1, 2)}
"""The size entries of each primitive that grow by the clearance (half extents and radii; a capsule's half length
stays, its radius grows)."""


def grown(fixtures: mujoco.MjSpec, clearance: float) -> mujoco.MjSpec:
    """A copy of ``fixtures`` whose primitive geoms are ``clearance`` [m] larger on every side (a mesh or plane is
    kept as it is: the IK's minimum distance alone then keeps the hand off it)."""
    out = mujoco.MjSpec.from_string(fixtures.to_xml())
    for geom in out.geoms:
        entries = GROWN_SIZE.get(geom.type)
        if entries is None:
            log.debug("fixture geom of type %s is not grown by the clearance", geom.type)
            continue
        size = list(geom.size)
        for i in entries:
            size[i] += clearance
        geom.size = size
    return out


class Fixtures:
    """The fixtures of a scene (an MjSpec whose first body is at the world frame) and the clearance [m] kept from
    them."""

    def __init__(self, fixtures: mujoco.MjSpec, clearance: float):
        self.clearance = float(clearance)
        self.grown = grown(fixtures, self.clearance)
        self.surface = ObjectSurface(fixtures)

    def add_to(self, mj: mujoco.MjSpec) -> mujoco.MjsBody:
        """The grown fixtures as the mocap body `FIXTURE_BODY` of the IK model ``mj``."""
        return add_object(mj, self.grown, FIXTURE_BODY)

    def push_out(self, points: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """``points`` (n, 3) [m] (world frame), each one closer than the clearance to a fixture moved out to the
        clearance: along the nearest surface's normal from outside; from inside, through the face that the segment
        from ``origin`` (3,) (the wrist, outside every fixture) to the point entered by (the nearest face of a point
        deep in a thin table top is its underside)."""
        out = np.array(points, float)
        origin = np.asarray(origin, float)
        for k, p in enumerate(out):
            hit = self.surface.nearest(p, self.clearance)
            if hit is None:
                continue
            point, dist, normal = hit
            if dist < 0:
                entered = self._entry(origin, p)
                if entered is None:
                    continue
                point, normal = entered
                dist = float((p - point) @ normal)
            out[k] = p + (self.clearance - dist) * normal
        return out

    def _entry(self, origin: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Where the segment ``origin`` -> ``p`` enters the fixtures, and the outward normal there."""
        v = p - origin
        length = float(np.linalg.norm(v))
        if length < 1e-9:
            return None
        u = v / length
        s = self.surface.ray(origin, u)
        if s is None or s > length:
            return None
        hit = self.surface.nearest(origin + max(s - 1e-4, 0.0) * u, 1e-2)  # just outside the entry point
        return None if hit is None else (hit[0], hit[2])

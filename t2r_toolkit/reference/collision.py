"""The hand's collision groups (palm and one group per finger, from the kinematic tree) and pair distances."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from t2r_toolkit.sim.objects import is_collision_geom


# -- the hand's collision groups, derived from the kinematic tree ---------------------------------------
@dataclass(frozen=True)
class CollisionGroups:
    """Collision geoms of a compiled hand grouped from its tree: the palm (the base body's weld) and one group per
    finger (each jointed subtree hanging off the palm, split where it branches), named by its first body."""

    palm: tuple[int, ...]
    fingers: dict[str, tuple[int, ...]]
    finger_roots: dict[str, tuple[int, ...]]
    """Geoms welded to each finger's first body (in contact with the palm by design: not a palm pair)."""
    finger_bodies: dict[str, tuple[int, ...]]
    """Bodies of each jointed subtree hanging off the palm (unsplit: fingers sharing a moving link are one entry)."""

    def pairs(self, kind: Literal["finger-finger", "finger-palm", "all"] = "all") -> np.ndarray:
        """(P, 2) geom-id pairs: different fingers, and/or finger (beyond its first link) and palm."""
        out: list[tuple[int, int]] = []
        names = list(self.fingers)
        if kind in ("finger-finger", "all"):
            for i, a in enumerate(names):
                for b in names[i + 1:]:
                    out += [(min(g, h), max(g, h)) for g in self.fingers[a] for h in self.fingers[b]]
        if kind in ("finger-palm", "all"):
            for name, geoms in self.fingers.items():
                root = set(self.finger_roots[name])
                out += [(min(g, h), max(g, h)) for g in geoms if g not in root for h in self.palm]
        return np.array(sorted(set(out)), int).reshape(-1, 2)


def refresh_body_collision(model: mujoco.MjModel) -> None:
    """Recompute the per-body fields the compiler derives from the geoms (the broadphase filters body pairs with
    them): after changing geom contact bits or margins on a compiled model, MuJoCo would otherwise miss pairs
    within the new margins."""
    for b in range(model.nbody):
        geoms = np.nonzero(model.geom_bodyid == b)[0]
        model.body_contype[b] = np.bitwise_or.reduce(model.geom_contype[geoms]) if len(geoms) else 0
        model.body_conaffinity[b] = np.bitwise_or.reduce(model.geom_conaffinity[geoms]) if len(geoms) else 0
        model.body_margin[b] = model.geom_margin[geoms].max() if len(geoms) else 0.0


def collision_groups(model: mujoco.MjModel, base_body: int, *, skip_bodies: set[int] = frozenset()) -> CollisionGroups:
    """Group the hand's collision geoms by finger from the tree below ``base_body`` (no hand-specific lists).

    Each jointed subtree hanging off the palm is one finger for the cold start's seed mix (``finger_bodies``: its
    joints move together). For collision it is split where it branches: two fingers that share a moving link (the
    Schunk SVH's ring and little finger on its palm-curvature link) are two groups, and the shared links above the
    branch a third, so that the fingers are kept apart from each other and from the shared link like any others.
    """
    weld = model.body_weldid[base_body]
    palm_bodies = {b for b in range(model.nbody) if model.body_weldid[b] == weld and b not in skip_bodies}
    if weld == 0:  # fixed base: the palm is every body welded to the world, less the world itself
        palm_bodies = {b for b in palm_bodies if b != 0}
    children: dict[int, list[int]] = {}
    for b in range(1, model.nbody):
        children.setdefault(int(model.body_parentid[b]), []).append(b)
    geoms_of: dict[int, list[int]] = {}
    for g in range(model.ngeom):
        if is_collision_geom(model, g):
            geoms_of.setdefault(int(model.geom_bodyid[g]), []).append(g)

    def subtree(root: int) -> list[int]:
        stack, bodies = [root], []
        while stack:
            b = stack.pop()
            bodies.append(b)
            stack.extend(children.get(b, []))
        return bodies

    moving = {b for b in range(model.nbody) if model.body_jntnum[b] > 0}

    def branches(root: int) -> list[tuple[int, list[int]]]:
        """(first body, bodies) of each collision group of the subtree at ``root``: down to the first body where
        two or more child subtrees move, then each of those subtrees the same way."""
        group, out, stack = [], [], [root]
        while stack:
            b = stack.pop()
            group.append(b)
            kids = children.get(b, [])
            jointed = [c for c in kids if moving & set(subtree(c))]
            if len(jointed) >= 2:
                for c in kids:
                    if c in jointed:
                        out += branches(c)
                    else:
                        group += subtree(c)
            else:
                stack.extend(kids)
        return [(root, group), *out]

    def name_of(body: int) -> str:
        return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"

    fingers, roots, finger_bodies = {}, {}, {}
    for parent in sorted(palm_bodies):
        for root in children.get(parent, []):
            if root in palm_bodies or root in skip_bodies:
                continue
            finger_bodies[name_of(root)] = tuple(sorted(subtree(root)))
            for first, bodies in branches(root):
                geoms = tuple(g for b in sorted(bodies) for g in geoms_of.get(b, []))
                if geoms:
                    name = name_of(first)
                    fingers[name] = geoms
                    first_weld = model.body_weldid[first]
                    roots[name] = tuple(g for g in geoms if model.body_weldid[model.geom_bodyid[g]] == first_weld)
    palm = tuple(g for b in sorted(palm_bodies) for g in geoms_of.get(b, []))
    return CollisionGroups(palm=palm, fingers=fingers, finger_roots=roots, finger_bodies=finger_bodies)


def pair_distances(model: mujoco.MjModel, data: mujoco.MjData, pairs: np.ndarray, distmax: float = 0.01) -> np.ndarray:
    """Signed distance [m] of each geom pair (negative: penetration depth) at the current kinematics, by
    ``mj_geomDistance``, capped at ``distmax`` (pairs whose bounding spheres are farther apart are skipped as
    ``distmax``). Run ``mj_kinematics`` first."""
    out = np.full(len(pairs), float(distmax))
    if not len(pairs):
        return out
    g1, g2 = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(data.geom_xpos[g1] - data.geom_xpos[g2], axis=1)
    near = np.nonzero(d <= model.geom_rbound[g1] + model.geom_rbound[g2] + distmax)[0]
    fromto = np.empty(6)
    for i in near:
        out[i] = mujoco.mj_geomDistance(model, data, int(g1[i]), int(g2[i]), distmax, fromto)
    return out


def penetration_depths(model: mujoco.MjModel, data: mujoco.MjData, pairs: np.ndarray) -> np.ndarray:
    """Penetration depth [m] (>= 0) of each geom pair at the current kinematics."""
    return np.maximum(0.0, -pair_distances(model, data, pairs, 0.0))

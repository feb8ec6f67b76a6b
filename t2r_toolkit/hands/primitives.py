"""Collision primitives: a hand's boxes, cylinders, ellipsoids and meshes replaced by fitted capsules (or spheres).

MuJoCo's box-box collider returns up to 8 contacts a pair and a mesh or cylinder pair goes through the general
convex collider; a capsule against a box, a capsule or a sphere is a closed-form test with at most 2 contacts,
which the constraint solver pays for as well. `capsule_collisions(mj, tolerance_m)` rewrites a hand's MjSpec in
place (the hand file's ``collision.geoms = "capsules"``):

- each such geom becomes the capsule whose surface is nearest to the geom's collision surface (a mesh's convex
  hull, which is what MuJoCo collides), fitted on the geom's own axes: the symmetric surface deviation (the
  largest distance from either surface to the other, `CapsuleFit.deviation_m`) is minimised over radius and
  half-length; a fit of half-length zero is a sphere;
- a geom whose best fit deviates more than ``tolerance_m`` is kept as it is (a 2.5 mm palm plate is no capsule);
- the geom keeps its name, parent body, contact bits, friction and solver parameters, so the region sensors (by
  geom name), the model's excludes (by body) and the IK's collision groups (by body) see the same geoms;
- the bodies' inertias are frozen first, so the swap changes no mass or inertia.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

FITTED_TYPES = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
                int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid", int(mujoco.mjtGeom.mjGEOM_MESH): "mesh"}
"""The geom types replaced (capsules, spheres and planes are already cheap)."""
SAMPLES_PER_AXIS = 9
"""Surface samples per edge of a face (boxes) or per parameter (capsules)."""
HULL_SAMPLES = 600
"""Surface samples of a mesh's convex hull besides its vertices (2 mm apart on a 3 x 2 x 1.5 cm link)."""


@dataclass(frozen=True)
class CapsuleFit:
    """A capsule in the fitted geom's frame: centre ``pos (3,)`` [m], axis ``axis (3,)`` (unit), ``radius`` and
    ``half_length`` [m] (0: a sphere), and its ``deviation_m``, the symmetric surface deviation from the geom."""

    pos: np.ndarray
    axis: np.ndarray
    radius: float
    half_length: float
    deviation_m: float

    @property
    def sphere(self) -> bool:
        return self.half_length == 0.0


# -- surfaces, sampled ---------------------------------------------------------------------------------------
def box_surface(half: np.ndarray, n: int = SAMPLES_PER_AXIS) -> np.ndarray:
    """(M, 3) points on the surface of the box of half-extents ``half`` (3,), edges and corners included."""
    u = np.linspace(-1.0, 1.0, n)
    a, b = (g.ravel() for g in np.meshgrid(u, u))
    faces = []
    for k in range(3):
        i, j = [x for x in range(3) if x != k]
        for side in (-1.0, 1.0):
            p = np.zeros((len(a), 3))
            p[:, i], p[:, j], p[:, k] = a, b, side
            faces.append(p)
    return np.unique(np.concatenate(faces), axis=0) * half


def capsule_surface(axis: np.ndarray, radius: float, half_length: float, n: int = SAMPLES_PER_AXIS) -> np.ndarray:
    """(M, 3) points on a capsule centred at the origin along unit ``axis``."""
    e = np.eye(3)[np.argmin(np.abs(axis))]
    u = np.cross(axis, e)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    phi = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    ring = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v  # (2n, 3)
    side = (np.linspace(-half_length, half_length, n)[:, None, None] * axis + radius * ring[None]).reshape(-1, 3)
    theta = np.linspace(0, np.pi / 2, n)[1:]
    caps = []
    for s in (-1.0, 1.0):
        caps.append((s * (half_length + radius * np.sin(theta))[:, None, None] * axis
                     + (radius * np.cos(theta))[:, None, None] * ring[None]).reshape(-1, 3))
    return np.concatenate([side, *caps])


def segment_distance(points: np.ndarray, axis: np.ndarray, half_length: float) -> np.ndarray:
    """(M,) distance of ``points`` (M, 3) to the segment ``[-half_length, half_length] * axis``."""
    t = np.clip(points @ axis, -half_length, half_length)
    return np.linalg.norm(points - t[:, None] * axis, axis=1)


def box_distance(points: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(M,) signed distance of ``points`` to the box of half-extents ``half`` (negative inside)."""
    q = np.abs(points) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def capsule_deviation(surface: np.ndarray, distance, axis: np.ndarray, radius: float, half_length: float) -> float:
    """Symmetric surface deviation [m]: the larger of the geom surface's (``surface`` (M, 3)) largest distance to
    the capsule's surface and the capsule surface's largest distance to the geom's (``distance(points)``: signed)."""
    to_capsule = np.abs(segment_distance(surface, axis, half_length) - radius).max()
    to_geom = np.abs(distance(capsule_surface(axis, radius, half_length))).max()
    return float(max(to_capsule, to_geom))


def _fit(surface: np.ndarray, distance, extents: np.ndarray) -> CapsuleFit:
    """The capsule along the longest of the principal ``extents`` (3,) (half-extents on the frame's axes) that
    minimises the deviation from the geom (its ``surface`` samples, its signed ``distance``)."""
    from scipy.optimize import minimize  # only when a hand asks for capsules

    order = np.argsort(extents)[::-1]
    a, b, c = extents[order]
    axis = np.eye(3)[order[0]]
    rho = np.hypot(b, c)
    r0 = 0.5 * (c + rho)  # in the cross-section: half-way between the flat side and the corner

    def cost(x):
        r, h = abs(x[0]), abs(x[1])
        return capsule_deviation(surface, distance, axis, r, h)

    x0 = np.array([r0, max(a - r0, 0.0)])
    best = minimize(cost, x0, method="Nelder-Mead", options={"xatol": 5e-5, "fatol": 1e-5, "maxiter": 200}).x
    r, h = abs(float(best[0])), abs(float(best[1]))
    sphere = minimize(lambda x: cost([x[0], 0.0]), [np.linalg.norm(extents) / np.sqrt(3)], method="Nelder-Mead",
                      options={"xatol": 5e-5, "fatol": 1e-5}).x
    deviation, rs = cost([r, h]), abs(float(sphere[0]))
    if h < 1e-4 or cost([rs, 0.0]) <= deviation + 1e-5:  # a sphere as good: the cheaper primitive
        r, h, deviation = rs, 0.0, cost([rs, 0.0])
    return CapsuleFit(np.zeros(3), axis, r, h, float(deviation))


@lru_cache(maxsize=512)
def fit_box(half: tuple[float, float, float]) -> CapsuleFit:
    """The fitted capsule of a box of half-extents ``half`` [m], in the box's frame."""
    h = np.asarray(half, float)
    return _fit(box_surface(h), lambda p: box_distance(p, h), h)


_CONVEX_FITS: dict[str, CapsuleFit] = {}
"""Fits by the hull's vertices (rounded to 0.1 um): a hand's meshes are fitted once a process."""


def fit_convex(vertices: np.ndarray) -> CapsuleFit:
    """The fitted capsule of the convex hull of ``vertices`` (V, 3) [m], in the vertices' frame: its axis along
    the longest side of the hull's oriented bounding box (trimesh), the deviation measured against the hull."""
    vertices = np.asarray(vertices, float)
    key = hashlib.sha1(np.ascontiguousarray(np.round(vertices, 7)).tobytes()).hexdigest()
    if key not in _CONVEX_FITS:
        _CONVEX_FITS[key] = _fit_convex(vertices)
    return _CONVEX_FITS[key]


def _fit_convex(vertices: np.ndarray) -> CapsuleFit:
    import trimesh

    hull = trimesh.convex.convex_hull(vertices)
    box = hull.bounding_box_oriented.primitive  # the hull's oriented bounding box
    T_geom_box, extents = np.asarray(box.transform, float), 0.5 * np.asarray(box.extents, float)
    R, t = T_geom_box[:3, :3], T_geom_box[:3, 3]
    local = (hull.vertices - t) @ R  # hull in the box frame
    local_hull = trimesh.Trimesh(local, hull.faces, process=False)
    samples = trimesh.sample.sample_surface_even(local_hull, HULL_SAMPLES, seed=0)[0]
    surface = np.concatenate([local, samples])  # the corners, and the faces evenly
    normals = local_hull.face_normals
    offsets = np.einsum("ij,ij->i", normals, local[local_hull.faces[:, 0]])

    def distance(points):
        """Signed distance to the hull by its face planes: exact inside it and outside its faces; beyond its edges
        a lower bound (where a capsule, rounded inside the hull's edges, seldom is)."""
        return (points @ normals.T - offsets).max(axis=1)

    fit = _fit(surface, distance, extents)
    return CapsuleFit(t + R @ fit.pos, R @ fit.axis, fit.radius, fit.half_length, fit.deviation_m)


def fit_geom(model: mujoco.MjModel, g: int) -> CapsuleFit | None:
    """The fitted capsule of compiled geom ``g`` in its own frame, or None for a type that is not replaced."""
    kind = FITTED_TYPES.get(int(model.geom_type[g]))
    size = model.geom_size[g]
    if kind == "box":
        return fit_box(tuple(float(x) for x in size))
    if kind == "mesh":
        m = int(model.geom_dataid[g])
        start, count = model.mesh_vertadr[m], model.mesh_vertnum[m]
        return fit_convex(model.mesh_vert[start:start + count])
    if kind in ("cylinder", "ellipsoid"):
        # both as the convex hull of their sampled surface: a cylinder's flat ends, an ellipsoid's axes
        phi = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        if kind == "cylinder":
            ring = np.c_[size[0] * np.cos(phi), size[0] * np.sin(phi)]
            points = np.concatenate([np.c_[ring, np.full(24, z)] for z in (-size[1], size[1])])
        else:
            theta = np.linspace(0, np.pi, 13)
            points = np.array([[size[0] * np.sin(t) * np.cos(p), size[1] * np.sin(t) * np.sin(p),
                                size[2] * np.cos(t)] for t in theta for p in phi])
        return fit_convex(points)
    return None


# -- the MjSpec rewrite ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GeomFit:
    """What became of one collision geom: its name, original type, the fit's primitive and deviation [m]."""

    name: str
    original: str
    primitive: str
    """``capsule``, ``sphere``, or the original type where the fit was beyond the tolerance."""
    deviation_m: float


def capsule_collisions(mj: mujoco.MjSpec, tolerance_m: float) -> list[GeomFit]:
    """Replace, in ``mj``, every collision box, cylinder, ellipsoid and mesh whose fitted capsule deviates at most
    ``tolerance_m`` [m] from it (see the module docstring); returns one `GeomFit` per geom considered."""
    compiled = mj.copy()  # the geoms' frames in their bodies, the mesh hulls, the bodies' inertias
    model = compiled.compile()
    fits: list[tuple[mujoco.MjsGeom, int, CapsuleFit]] = []
    out = []
    for geom, twin in zip(mj.geoms, compiled.geoms):
        g = twin.id
        if g < 0 or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        fit = fit_geom(model, g)
        if fit is None:
            continue
        name = geom.name or f"geom {g}"
        kind = FITTED_TYPES[int(model.geom_type[g])]
        keep = fit.deviation_m > tolerance_m
        out.append(GeomFit(name, kind, kind if keep else ("sphere" if fit.sphere else "capsule"), fit.deviation_m))
        if not keep:
            fits.append((geom, g, fit))
    if not fits:
        return out
    _freeze_inertia(mj, compiled, model, {int(model.geom_bodyid[g]) for _, g, _ in fits})
    pose = {}
    for geom, g, fit in fits:
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, fit.axis)
        q_body = np.zeros(4)
        mujoco.mju_mulQuat(q_body, model.geom_quat[g], quat)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        pose[g] = (model.geom_pos[g] + R.reshape(3, 3) @ fit.pos, q_body)  # in the body frame
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE if fit.sphere else mujoco.mjtGeom.mjGEOM_CAPSULE
        geom.size = [fit.radius, fit.half_length, 0.0]
        geom.meshname = ""
        geom.fromto = [np.nan] * 6
        geom.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
        geom.pos, geom.quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    framed = [(geom, g) for geom, g, _ in fits if geom.frame is not None]
    frames = {}
    if framed:  # a geom inside <frame>: its pose is in the frame's coordinates, measured at the origin
        placed = mj.copy().compile()  # (the same geom order: the ids are the first compile's)
        frames = {g: (placed.geom_pos[g].copy(), placed.geom_quat[g].copy()) for _, g in framed}
    for geom, g, _ in fits:
        pos, quat = pose[g]
        if g in frames:
            p_frame, q_frame = frames[g]
            inv = np.zeros(4)
            mujoco.mju_negQuat(inv, q_frame)
            local = np.zeros(3)
            mujoco.mju_rotVecQuat(local, pos - p_frame, inv)
            q_local = np.zeros(4)
            mujoco.mju_mulQuat(q_local, inv, quat)
            pos, quat = local, q_local
        geom.pos, geom.quat = list(pos), list(quat)
    return out


def _freeze_inertia(mj: mujoco.MjSpec, compiled: mujoco.MjSpec, model: mujoco.MjModel, bodies: set[int]) -> None:
    """Give ``bodies`` (ids in ``model``, compiled from ``compiled``, a copy of ``mj``) the inertia they compiled
    with, so that changing their geoms changes none."""
    for body, twin in zip(mj.bodies, compiled.bodies):
        b = twin.id
        if b not in bodies or body.explicitinertial:
            continue
        body.mass, body.ipos, body.iquat = float(model.body_mass[b]), model.body_ipos[b], model.body_iquat[b]
        body.inertia = model.body_inertia[b]
        body.fullinertia = [np.nan] * 6
        body.explicitinertial = True
    if mj.compiler.inertiafromgeom == mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_TRUE:
        mj.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO

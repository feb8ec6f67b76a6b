"""Show any MuJoCo model in viser: one mesh per geom, one frame per body, regions recoloured by contact state.

viser has no MJCF loader, so `MjView` builds a triangle mesh per geom (primitives through trimesh, mesh
geoms from the model's own vertices) under a frame per body; `update(data)` moves only the body frames (a
handful of messages per tick, not one per geom). Several hands side by side are several `MjView`s with
different ``offset``s under different roots. The server binds 127.0.0.1 unless told otherwise (viser's own
default is every interface).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

# Region colours (RGB 0-255) by contact state, as in the paper's feedback view.
MATCH = (40, 200, 80)         # the robot touches where the human touches
MISSED = (255, 170, 0)        # the human touches, the robot would not
EXTRA = (230, 40, 40)         # the robot touches where the human does not
IDLE = (120, 150, 200)        # no contact on either side


def serve(host: str = "127.0.0.1", port: int = 8080):
    """A viser server on ``host:port`` (loopback by default; port 0 picks a free one)."""
    import viser

    server = viser.ViserServer(host=host, port=port, verbose=False)
    return server


def geom_mesh(model: mujoco.MjModel, geom: int) -> trimesh.Trimesh | None:
    """The geom's surface in its own frame, or None for geoms that have none (planes become a thin slab)."""
    kind = model.geom_type[geom]
    size = model.geom_size[geom]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        sphere.apply_scale(size)
        return sphere
    if kind == mujoco.mjtGeom.mjGEOM_PLANE:
        extent = size[:2] * 2 if size[0] > 0 else np.array([2.0, 2.0])
        slab = trimesh.creation.box(extents=[extent[0], extent[1], 0.002])
        slab.apply_translation([0, 0, -0.001])
        return slab
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh_id = model.geom_dataid[geom]
        start, count = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
        fstart, fcount = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
        vertices = model.mesh_vert[start:start + count]
        faces = model.mesh_face[fstart:fstart + fcount]
        return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    return None


@dataclass
class _Body:
    frame: object
    body: int


class MjView:
    """A MuJoCo model in a viser scene under ``root`` (e.g. ``/leap``), shifted by ``offset`` [m].

    ``groups``: geom groups to show (MuJoCo's default groups 0-2; sites and group-3 helpers are hidden).
    """

    def __init__(self, server, model: mujoco.MjModel, *, root: str = "/scene",
                 offset: Sequence[float] = (0.0, 0.0, 0.0), groups: Sequence[int] = (0, 1, 2)):
        self.server = server
        self.model = model
        self.root = root.rstrip("/")
        self.offset = np.asarray(offset, float)
        self._bodies: list[_Body] = []
        self.meshes: dict[int, object] = {}
        self._base_colors: dict[int, tuple[int, int, int]] = {}
        shown = set(groups)
        bodies_with_geoms = sorted({int(model.geom_bodyid[g]) for g in range(model.ngeom)
                                    if model.geom_group[g] in shown})
        for b in bodies_with_geoms:
            frame = server.scene.add_frame(f"{self.root}/body_{b}", show_axes=False)
            self._bodies.append(_Body(frame, b))
        for g in range(model.ngeom):
            if model.geom_group[g] not in shown or model.geom_rgba[g, 3] == 0:
                continue
            mesh = geom_mesh(model, g)
            if mesh is None:
                continue
            color = tuple(int(c) for c in np.clip(model.geom_rgba[g, :3] * 255, 0, 255))
            name = model.geom(g).name or f"geom_{g}"
            handle = server.scene.add_mesh_simple(
                f"{self.root}/body_{model.geom_bodyid[g]}/{name.replace('/', '_')}",
                vertices=mesh.vertices.astype(np.float32), faces=mesh.faces.astype(np.uint32), color=color,
                position=model.geom_pos[g], wxyz=model.geom_quat[g], flat_shading=False)
            self.meshes[g] = handle
            self._base_colors[g] = color

    def update(self, data: mujoco.MjData) -> None:
        """Move every body frame to its pose in ``data`` (call inside ``server.atomic()`` to batch)."""
        for body in self._bodies:
            body.frame.position = data.xpos[body.body] + self.offset
            body.frame.wxyz = data.xquat[body.body]

    def color_geoms(self, geoms: Sequence[int], color: tuple[int, int, int] | None) -> None:
        """Recolour geoms (None restores the model's colour); only sends when the colour changes."""
        for g in geoms:
            handle = self.meshes.get(int(g))
            if handle is None:
                continue
            target = self._base_colors[int(g)] if color is None else tuple(color)
            if tuple(handle.color) != target:
                handle.color = target


def region_state_colors(robot: np.ndarray, human: np.ndarray | None) -> list[tuple[int, int, int]]:
    """Per-region colour from robot contact ``(K,)`` and the human's aligned touch ``(K,)`` (or None)."""
    robot = np.asarray(robot, bool)
    human = np.zeros_like(robot) if human is None else np.asarray(human, bool)
    out = []
    for r, h in zip(robot, human):
        out.append(MATCH if r and h else EXTRA if r else MISSED if h else IDLE)
    return out


class RegionHighlighter:
    """Colours a hand's tactile-region geoms in an `MjView` by contact state."""

    def __init__(self, view: MjView, region_geoms: Sequence[Sequence[int]]):
        self.view = view
        self.region_geoms = [list(g) for g in region_geoms]

    @classmethod
    def for_hand(cls, view: MjView, hand) -> RegionHighlighter:
        model = hand.model
        geoms = [[model.geom(hand.prefix + name).id for name in cfg.geoms]
                 for cfg in hand.spec.tactile_regions.values()]
        return cls(view, geoms)

    def show(self, robot: np.ndarray, human: np.ndarray | None = None) -> None:
        for geoms, color in zip(self.region_geoms, region_state_colors(robot, human)):
            self.view.color_geoms(geoms, color)

"""Show any MuJoCo model in viser: one mesh per geom, one frame per body, regions recoloured by contact state.

viser has no MJCF loader, so `MjView` builds a triangle mesh per geom (primitives through trimesh, mesh
geoms from the model's own vertices) under a frame per body, the frames nested along the kinematic tree;
`update(data)` sends only the body frames whose pose relative to their parent moved by more than a tolerance (a
wrist move is one frame, a finger joint one orientation; never one message per geom). Several hands side by side
are several `MjView`s with
different ``offset``s under different roots. The server binds 127.0.0.1 unless told otherwise (viser's own
default is every interface), and takes WebSocket connections only from its own page (`OriginCheck`): the viewer's
buttons start, stop and discard episodes, and any web page open in the same browser could otherwise drive them.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import socket
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from http import HTTPStatus
from typing import Any
from urllib.parse import urlsplit

import mujoco
import numpy as np
import trimesh

# Region colours (RGB 0-255) by contact state, as in the paper's feedback view.
MATCH = (40, 200, 80)         # the robot touches where the human touches
MISSED = (255, 170, 0)        # the human touches, the robot would not
EXTRA = (230, 40, 40)         # the robot touches where the human does not
IDLE = (120, 150, 200)        # no contact on either side


log = logging.getLogger(__name__)


def serve(host: str = "127.0.0.1", port: int = 8080):
    """A viser server on ``host:port`` (loopback by default; port 0 picks a free one) that refuses WebSocket
    connections from any page but its own (`OriginCheck`)."""
    import viser

    started = []
    try:
        with checked_handshakes(OriginCheck(host)):
            started.append(viser.ViserServer(host=host, port=port, verbose=False))
    except BaseException:
        for server in started:  # it serves without the check: never leave it running
            server.stop()
        raise
    return started[0]


class OriginCheck:
    """Accepts a WebSocket handshake only from the viewer's own page, as a browser names it in ``Origin``.

    Browsers send ``Origin`` with every WebSocket handshake, and a page cannot forge it. Accepted: an ``http(s)``
    origin on the port the connection came to, whose host is ``localhost``, a loopback address, the address the
    connection came to (the page was loaded from this server at that address), the ``host`` the server was given,
    or this machine's name. Refused with 403: any other page (``http://evil.example``, or a page of another server
    on this machine), a DNS name that merely points here (DNS rebinding), and a handshake without ``Origin``
    (not a browser page; a program on this machine could delete the files directly anyway). Plain HTTP requests
    (the page and its scripts) are served to anyone, as before.
    """

    def __init__(self, host: str):
        wildcard = host in ("", "0.0.0.0", "::")
        self.names = {"localhost"} | ({host.lower()} if host and not wildcard else set())
        if wildcard or not _is_loopback(host):  # other machines may open it by this machine's name
            self.names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
        self._refused: set[str] = set()

    def allows(self, origin: str | None, local_address: tuple) -> bool:
        """Whether a page from ``origin`` may connect to this server at ``local_address`` (host, port, ...)."""
        if not origin:
            return False
        try:
            url = urlsplit(origin)
            origin_port = url.port or {"http": 80, "https": 443}.get(url.scheme)
        except ValueError:
            return False
        host = (url.hostname or "").lower()
        if url.scheme not in ("http", "https") or not host or origin_port != local_address[1]:
            return False
        if host in self.names:
            return True
        try:
            ip = ipaddress.ip_address(host)
        except ValueError:
            return False  # a DNS name we were not given: it may point here only to reach this server
        local = ipaddress.ip_address(str(local_address[0]).split("%")[0])
        local = getattr(local, "ipv4_mapped", None) or local
        return ip.is_loopback or ip == local

    def __call__(self, connection: Any, request: Any) -> Any:
        """websockets' ``process_request``: None lets the handshake go on, a response refuses it."""
        if request.headers.get("Upgrade", "").lower() != "websocket":
            return None
        origin = request.headers.get("Origin")
        if self.allows(origin, connection.local_address):
            return None
        if origin not in self._refused:  # once per origin: a hostile page may retry in a loop
            self._refused.add(str(origin))
            log.warning("viewer: refused a connection from %s: only the viewer's own page may connect",
                        f"the page {origin}" if origin else "a program that names no page (no Origin)")
        return connection.respond(HTTPStatus.FORBIDDEN, "this viewer takes connections from its own page only\n")


_HOOK = threading.Lock()


@contextmanager
def checked_handshakes(check) -> Iterator[None]:
    """Run ``check(connection, request)`` (a websockets ``process_request``) before every handshake of the viser
    servers started inside this block.

    viser (1.1) has no public hook on its handshake: its server thread calls ``websockets.asyncio.server.serve(...,
    process_request=its_http_handler)`` (again with the next port while one is taken), and `ViserServer.__init__`
    returns once that server listens. So, for the length of this block only, that one public function is wrapped
    to put ``check`` in front of viser's handler. Should viser stop calling it (an upgrade), this raises instead of
    serving a viewer that any page can drive; ``tests/test_viewer_origin.py`` shows the wrapping still works.
    """
    import websockets.asyncio.server as ws

    original = ws.serve
    calls = []

    def serve(*args: Any, process_request: Any = None, **kwargs: Any) -> Any:
        calls.append(1)

        def guarded(connection: Any, request: Any) -> Any:
            refused = check(connection, request)
            if refused is not None or process_request is None:
                return refused
            return process_request(connection, request)

        return original(*args, process_request=guarded, **kwargs)

    with _HOOK:
        ws.serve = serve
        try:
            yield
        finally:
            ws.serve = original
    if not calls:
        import viser

        from t2r_toolkit.errors import T2RError

        raise T2RError(f"viser {viser.__version__} no longer starts its server through websockets.asyncio.server."
                       "serve, so the viewer cannot refuse other pages' connections; pip install viser==1.1.1 (the version "
                       "t2r_toolkit.viewer.checked_handshakes was written for), or run without the viewer")


def _is_loopback(host: str) -> bool:
    try:
        return host == "localhost" or ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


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


POSITION_TOLERANCE_M = 2e-4
"""[m] a body frame's position is sent again once it is this far from the one last sent ..."""
ANGLE_TOLERANCE_RAD = 2e-3
"""... and its orientation once it has turned this much (0.11 deg; 0.2 mm at a 10 cm finger, under a pixel of the
default 1280-pixel view); a fingertip at the end of a four-link chain is then at most about 1 mm off."""


def quat_conj_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """conj(a) * b for unit quaternions (N, 4) wxyz: b's rotation in a's frame."""
    w0, v0 = a[:, :1], -a[:, 1:]
    w1, v1 = b[:, :1], b[:, 1:]
    return np.hstack([w0 * w1 - np.sum(v0 * v1, axis=1, keepdims=True), w0 * v1 + w1 * v0 + np.cross(v0, v1)])


def rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """conj(q) applied to vectors (N, 3), q (N, 4) unit wxyz: world vectors in q's frame."""
    w, u = q[:, :1], -q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


class MjView:
    """A MuJoCo model in a viser scene under ``root`` (e.g. ``/leap``), shifted by ``offset`` [m].

    ``groups``: geom groups to show (MuJoCo's default groups 0-2; sites and group-3 helpers are hidden). A body's
    frame is sent again once its pose relative to its parent frame moved more than ``position_tolerance_m`` [m] or
    turned more than ``angle_tolerance_rad`` [rad] from the pose last sent (0 sends every change).
    """

    def __init__(self, server, model: mujoco.MjModel, *, root: str = "/scene",
                 offset: Sequence[float] = (0.0, 0.0, 0.0), groups: Sequence[int] = (0, 1, 2),
                 position_tolerance_m: float = POSITION_TOLERANCE_M, angle_tolerance_rad: float = ANGLE_TOLERANCE_RAD):
        self.server = server
        self.model = model
        self.root = root.rstrip("/")
        self.offset = np.asarray(offset, float)
        self.position_tolerance_m, self.angle_tolerance_rad = position_tolerance_m, angle_tolerance_rad
        self.meshes: dict[int, object] = {}
        self._base_colors: dict[int, tuple[int, int, int]] = {}
        shown = set(groups)
        bodies = sorted({int(model.geom_bodyid[g]) for g in range(model.ngeom) if model.geom_group[g] in shown})
        # each body's frame under the frame of its nearest shown ancestor (-1: the root, in the world + offset)
        index = {b: i for i, b in enumerate(bodies)}
        parents, paths = [], {}
        for b in bodies:
            a = int(model.body_parentid[b]) if b else -1
            while a > 0 and a not in index:
                a = int(model.body_parentid[a])
            parent = index.get(a, -1)
            parents.append(parent)
            paths[b] = f"{paths[bodies[parent]] if parent >= 0 else self.root}/body_{b}"
        self.bodies = np.array(bodies, int)
        """The shown bodies (those with a shown geom), parents before children."""
        self._parent = np.array(parents, int)
        self._frames = [server.scene.add_frame(paths[b], show_axes=False) for b in bodies]
        self._sent_pos = np.full((len(bodies), 3), np.nan)
        self._sent_quat = np.full((len(bodies), 4), np.nan)
        self.sent = 0
        """Frame poses sent so far (a position or an orientation each)."""
        for g in range(model.ngeom):
            if model.geom_group[g] not in shown or model.geom_rgba[g, 3] == 0:
                continue
            mesh = geom_mesh(model, g)
            if mesh is None:
                continue
            color = tuple(int(c) for c in np.clip(model.geom_rgba[g, :3] * 255, 0, 255))
            name = model.geom(g).name or f"geom_{g}"
            handle = server.scene.add_mesh_simple(
                f"{paths[int(model.geom_bodyid[g])]}/{name.replace('/', '_')}",
                vertices=mesh.vertices.astype(np.float32), faces=mesh.faces.astype(np.uint32), color=color,
                position=model.geom_pos[g], wxyz=model.geom_quat[g], flat_shading=False)
            self.meshes[g] = handle
            self._base_colors[g] = color

    def update(self, data) -> None:
        """Move the body frames to their poses in ``data`` (anything with ``xpos`` (nbody, 3) [m] and ``xquat``
        (nbody, 4) wxyz in the world, e.g. `mujoco.MjData`); call inside ``server.atomic()`` to batch. Only the
        frames whose pose relative to their parent frame changed by more than the tolerances are sent."""
        p_world = np.asarray(data.xpos, float)[self.bodies]
        q_world = np.asarray(data.xquat, float)[self.bodies]
        root = self._parent < 0
        parent = np.where(root, 0, self._parent)
        q_parent, p_parent = q_world[parent], p_world[parent]
        pos = np.where(root[:, None], p_world + self.offset, rotate_inverse(q_parent, p_world - p_parent))
        quat = np.where(root[:, None], q_world, quat_conj_mul(q_parent, q_world))
        moved = ~(np.linalg.norm(pos - self._sent_pos, axis=1) <= self.position_tolerance_m)  # NaN: never sent
        cos_half = np.abs(np.sum(quat * self._sent_quat, axis=1))
        turned = ~(cos_half >= math.cos(0.5 * self.angle_tolerance_rad))
        for i in np.flatnonzero(moved):
            self._frames[i].position = pos[i]
        for i in np.flatnonzero(turned):
            self._frames[i].wxyz = quat[i]
        self._sent_pos[moved], self._sent_quat[turned] = pos[moved], quat[turned]
        self.sent += int(moved.sum() + turned.sum())

    def shown_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """The world poses the page draws the shown bodies (`bodies`) at, from the frames last sent: positions
        (N, 3) [m] (the offset included) and orientations (N, 4) wxyz; NaN before the first `update`."""
        pos, quat = np.empty_like(self._sent_pos), np.empty_like(self._sent_quat)
        for i, parent in enumerate(self._parent):
            if parent < 0:
                pos[i], quat[i] = self._sent_pos[i], self._sent_quat[i]
                continue
            q = quat[parent:parent + 1]
            pos[i] = pos[parent] + rotate_inverse(q * [1.0, -1.0, -1.0, -1.0], self._sent_pos[i:i + 1])[0]
            quat[i] = quat_conj_mul(q * [1.0, -1.0, -1.0, -1.0], self._sent_quat[i:i + 1])[0]
        return pos, quat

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

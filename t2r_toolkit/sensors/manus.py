"""MANUS gloves through the public ZMQ bridge: CSV text lines -> `HandMotionFrame` in the operator frame.

``manus:tcp://HOST:8000`` PULLs (CONFLATE off: a recording loses nothing) the bridge's lines:
- 40 floats: ergonomics [deg], left hand 0-19 then right hand 20-39; per finger thumb..little:
  MCP spread, MCP stretch, PIP stretch, DIP stretch. Kept and attached to the next skeleton frame.
- 176 fields: one skeleton, glove id (hex) then 25 nodes x (x y z qx qy qz qw) [m].
- 352 fields: two skeletons, left then right (or chosen by ``glove_id``).

Node -> MANO keypoint mapping (25 nodes: 0 root; 1-4 thumb metacarpal, proximal, distal, tip;
then per finger metacarpal, proximal, intermediate, distal, tip: index 5-9, middle 10-14, ring
15-19, little 20-24). A joint sits at the base of the node after it, so MCP = proximal node::

    keypoint  0  1  2  3  4 | 5  6  7  8 | 9 10 11 12 | 13 14 15 16 | 17 18 19 20
    node      0  1  2  3  4 | 6  7  8  9 | 11 12 13 14 | 16 17 18 19 | 21 22 23 24

Frame conventions (option ``frame``):
- ``manus-yup-lh`` (the SDK's public sample): world positions, +Y up, left-handed (x right,
  z forward). Converted exactly (an axis permutation) to a right-handed z-up world
  (x = forward, y = left, z = up); then the operator frame is built from the keypoints:
  origin at the root, z towards the middle-finger MCP, y along index MCP - little MCP (towards
  the thumb for a right hand; reversed for a left hand) orthogonalised, x = y x z (out of the palm).
- ``manus-zup-rh``: world positions already right-handed z-up; same construction.
- ``operator``: already converted: node 0 carries T_world_wrist (x y z qx qy qz qw) and nodes
  1-24 are positions in the operator frame; keypoint 0 is the origin. Passed through bit for bit.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np

from t2r_toolkit.sensors.base import Driver, SensorError, ZmqPushEmulator, truthy
from t2r_toolkit.sensors.pose import matrix_to_wxyz, wxyz_to_matrix
from t2r_toolkit.sensors.zmq_link import ZmqReceiver, socket_options
from t2r_toolkit.types import HandMotionFrame

log = logging.getLogger(__name__)

NODES = 25
NODE_TO_KEYPOINT = (0, 1, 2, 3, 4, 6, 7, 8, 9, 11, 12, 13, 14, 16, 17, 18, 19, 21, 22, 23, 24)
"""MANO keypoint i = MANUS node NODE_TO_KEYPOINT[i]."""
SKELETON_FIELDS = 1 + NODES * 7
# convention -> (source axis for each world axis, its sign): world = sign * sdk[axis]
CONVENTIONS: dict[str, tuple[tuple[int, int, int], tuple[float, float, float]] | None] = {
    "manus-yup-lh": ((2, 0, 1), (1.0, -1.0, 1.0)),
    "manus-zup-rh": ((0, 1, 2), (1.0, 1.0, 1.0)),
    "operator": None,
}
MALFORMED = "malformed CSV line"


def sdk_to_world_matrix(frame: str) -> np.ndarray:
    """(3, 3) M with p_world = M @ p_sdk for a world-position convention."""
    axes, signs = CONVENTIONS[frame]  # type: ignore[misc]
    M = np.zeros((3, 3))
    for i, (a, s) in enumerate(zip(axes, signs)):
        M[i, a] = s
    return M


def parse_line(text: str) -> tuple[str, Any]:
    """``("ergonomics", (40,) deg)`` or ``("skeletons", [(glove_id, (25, 7) nodes), ...])``; ValueError if malformed."""
    fields = text.strip().split(",")
    n = len(fields)
    if n == 40:
        values = np.array([float(v) for v in fields])
        if not np.isfinite(values).all():
            raise ValueError("non-finite ergonomics")
        return "ergonomics", values
    if n not in (SKELETON_FIELDS, 2 * SKELETON_FIELDS):
        raise ValueError(f"{n} fields, expected 40, {SKELETON_FIELDS} or {2 * SKELETON_FIELDS}")
    skeletons = []
    for start in range(0, n, SKELETON_FIELDS):
        glove = fields[start].strip()
        int(glove, 16)  # the glove id is hex
        nodes = np.array([float(v) for v in fields[start + 1:start + SKELETON_FIELDS]]).reshape(NODES, 7)
        if not np.isfinite(nodes).all():
            raise ValueError("non-finite skeleton values")
        skeletons.append((glove, nodes))
    return "skeletons", skeletons


def operator_frame(keypoints_world: np.ndarray, side: str) -> np.ndarray:
    """(3, 3) R_world_op, columns x y z of the operator frame, from (21, 3) world keypoints."""
    kp = keypoints_world
    z = kp[9] - kp[0]
    u = (kp[5] - kp[17]) if side == "right" else (kp[17] - kp[5])
    nz = np.linalg.norm(z)
    if nz < 1e-6:
        raise ValueError("degenerate skeleton (middle MCP at the wrist)")
    z = z / nz
    y = u - (u @ z) * z
    ny = np.linalg.norm(y)
    if ny < 1e-6:
        raise ValueError("degenerate skeleton (index and little MCP in line with the middle finger)")
    y = y / ny
    return np.stack([np.cross(y, z), y, z], axis=1)


def skeleton_to_hand(nodes: np.ndarray, frame: str, side: str) -> tuple[np.ndarray, np.ndarray]:
    """(wrist (7,) T_world_op, keypoints (21, 3) [m] in the operator frame) of (25, 7) MANUS nodes."""
    if frame == "operator":
        keypoints = nodes[list(NODE_TO_KEYPOINT), :3].copy()
        keypoints[0] = 0.0
        x, y, z, qx, qy, qz, qw = nodes[0]
        return np.array([x, y, z, qw, qx, qy, qz]), keypoints
    axes, signs = CONVENTIONS[frame]  # type: ignore[misc]
    world = nodes[list(NODE_TO_KEYPOINT)][:, list(axes)] * np.array(signs)
    R = operator_frame(world, side)
    origin = world[0]
    keypoints = (world - origin) @ R
    keypoints[0] = 0.0
    return np.concatenate([origin, matrix_to_wxyz(R)]), keypoints


class ManusDriver(Driver):
    """``manus:tcp://HOST:8000``: MANUS hand motion via the CSV-over-ZMQ bridge.

    Options: ``side`` (``right``|``left``), ``frame`` (``manus-yup-lh``|``manus-zup-rh``|``operator``),
    ``glove_id`` (hex; picks the skeleton by id instead of by position; ``side`` must still name
    that glove's hand, it orients the operator frame), ``conflate`` (False; True
    keeps only the newest line, for live use), ``bind`` (False), ``idle_timeout`` [s] (None),
    ``max_message`` [bytes] (65536; a two-hand line is about 7 kB).
    No device time is sent: ``t_device`` is NaN, ``t_host`` the receive time.
    """

    scheme = "manus"
    kind = "hand_motion"
    emulator = "t2r_toolkit.sensors.manus:ManusEmulator"

    def __init__(self, target: str, **options: Any):
        super().__init__(target, **options)
        self.side = str(options.get("side", "right")).lower()
        if self.side not in ("right", "left"):
            raise SensorError(f"{self.uri}: side={self.side!r}; expected right or left")
        self.frame = str(options.get("frame", "manus-yup-lh"))
        if self.frame not in CONVENTIONS:
            raise SensorError(f"{self.uri}: frame={self.frame!r}; expected one of {', '.join(CONVENTIONS)}")
        glove = options.get("glove_id")
        self.glove_id = None if glove is None else int(str(glove), 16)
        link = socket_options(self.uri, {**options, "socket": "pull"})
        self._link = ZmqReceiver(target, self.uri, self.stats, **link)
        self._ergonomics: np.ndarray | None = None

    def _open_device(self) -> None:
        self._link.open()

    def _close_device(self) -> None:
        self._link.close()

    def _pick(self, skeletons: list[tuple[str, np.ndarray]]) -> np.ndarray | None:
        if self.glove_id is not None:
            for glove, nodes in skeletons:
                if int(glove, 16) == self.glove_id:
                    return nodes
            return None
        if len(skeletons) == 1:
            return skeletons[0][1]
        return skeletons[0 if self.side == "left" else 1][1]

    def _read(self, timeout: float | None) -> HandMotionFrame | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            data = self._link.recv(deadline)
            if data is None:
                return None
            t_host = time.time()
            self.stats.bytes += len(data)
            try:
                kind, value = parse_line(data.decode("ascii"))
                if kind == "ergonomics":
                    self._ergonomics = value[:20] if self.side == "left" else value[20:]
                    continue
                nodes = self._pick(value)
                if nodes is None:
                    self.stats.count("other glove id", "dropped")
                    continue
                wrist, keypoints = skeleton_to_hand(nodes, self.frame, self.side)
            except (ValueError, UnicodeDecodeError) as exc:
                self.stats.count(MALFORMED, "corrupt")
                log.debug("%s: %s: %s", self.uri, MALFORMED, exc)
                continue
            ergonomics, self._ergonomics = self._ergonomics, None
            return HandMotionFrame(t_device=math.nan, t_host=t_host, wrist=wrist, keypoints=keypoints,
                                   side=self.side, ergonomics=ergonomics)


# -- emulator -------------------------------------------------------------------------------------
# A right hand in its operator frame [m]: per finger (CMC/metacarpal base, MCP) and phalanx lengths.
_FINGERS = {  # name: (metacarpal base, MCP, (proximal, intermediate, distal) lengths, spread [rad])
    "index": ((0.0, 0.020, 0.010), (0.0, 0.025, 0.090), (0.045, 0.027, 0.022), 0.08),
    "middle": ((0.0, 0.000, 0.010), (0.0, 0.000, 0.095), (0.048, 0.030, 0.023), 0.0),
    "ring": ((0.0, -0.015, 0.010), (0.0, -0.020, 0.088), (0.044, 0.028, 0.022), -0.06),
    "little": ((0.0, -0.030, 0.010), (0.0, -0.040, 0.078), (0.035, 0.021, 0.020), -0.12),
}
_THUMB_CMC, _THUMB_MCP, _THUMB_LENGTHS = (0.012, 0.025, 0.025), (0.022, 0.048, 0.050), (0.032, 0.028)


def emulated_hand(k: int, rate: float = 90.0, side: str = "right") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The k-th sample of the emulator: (T_world_op (7,), nodes_op (25, 3) [m], flexion (5, 4) [rad]).

    A hand opening and closing at 0.5 Hz while the wrist circles and turns; the left hand is
    the right one mirrored in y. Keypoint 0 (the root) is the operator-frame origin.
    """
    t = k / rate
    close = 0.5 - 0.5 * math.cos(2 * math.pi * 0.5 * t)
    nodes = np.zeros((NODES, 3))
    flex = np.zeros((5, 4))
    # thumb: nodes 1-4 (CMC, MCP, IP, tip), bending towards the palm (+x) as the hand closes
    a = 0.3 + 0.6 * close
    d = np.array([math.sin(a), math.cos(a) * 0.6, math.cos(a) * 0.8])
    nodes[1], nodes[2] = _THUMB_CMC, _THUMB_MCP
    nodes[3] = nodes[2] + _THUMB_LENGTHS[0] * d
    d2 = np.array([math.sin(a + 0.3 * close), math.cos(a + 0.3 * close) * 0.6, math.cos(a + 0.3 * close) * 0.8])
    nodes[4] = nodes[3] + _THUMB_LENGTHS[1] * d2
    flex[0] = [0.3, a, 0.3 * close, 0.0]
    for f, (name, (base, mcp, lengths, spread)) in enumerate(_FINGERS.items()):
        i = 5 + 5 * f
        nodes[i], nodes[i + 1] = base, mcp
        angles = np.array([1.2, 1.4, 0.9]) * close + np.array([0.05, 0.1, 0.05])
        total = 0.0
        for j in range(3):
            total += angles[j]
            direction = np.array([math.sin(total), math.sin(spread) * math.cos(total), math.cos(spread) * math.cos(total)])
            nodes[i + 2 + j] = nodes[i + 1 + j] + lengths[j] * direction
        flex[f + 1] = [spread, *angles]
    if side == "left":
        nodes[:, 1] *= -1
    angle = 0.4 * math.sin(0.7 * t)
    axis = np.array([0.2, 0.5, 1.0]) / np.linalg.norm([0.2, 0.5, 1.0])
    q = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
    offset = 0.0 if side == "right" else -0.25
    position = [0.40 + 0.05 * math.sin(t), 0.10 * math.cos(t) + offset, 1.00 + 0.03 * math.sin(2 * t)]
    return np.concatenate([position, q]), nodes, flex


def sdk_line_fields(wrist: np.ndarray, nodes_op: np.ndarray, frame: str, glove_id: str) -> list[str]:
    """The 176 CSV fields of one skeleton in convention ``frame`` (node orientations = the wrist's)."""
    R = wxyz_to_matrix(wrist[3:7])
    world = wrist[:3] + nodes_op @ R.T
    M = sdk_to_world_matrix(frame)
    sdk = world @ M  # p_sdk = M^T p_world
    w, x, y, z = matrix_to_wxyz(M.T @ R @ M)
    fields = [glove_id]
    for p in sdk:
        fields += [repr(float(v)) for v in p] + [repr(float(x)), repr(float(y)), repr(float(z)), repr(float(w))]
    return fields


class ManusEmulator(ZmqPushEmulator):
    """A MANUS bridge stand-in: PUSH bound to ``tcp://127.0.0.1:PORT`` (``port=0``: a free one) at ~90 Hz.

    Streams `emulated_hand` in the public-sample convention (``frame``, default ``manus-yup-lh``):
    per tick a 40-float ergonomics line (``ergonomics=True``) then a 176-field right-hand skeleton
    (``hands="both"``: 352 fields, left then right). ``bad_every=N`` inserts a malformed line after
    every N skeletons (cycling: wrong field count, a non-number, a NaN). ``sent`` lists the k of
    every valid skeleton sent, in order.
    """

    def __init__(self, **kw: Any):
        super().__init__(**kw)
        self.rate = self.rate or 90.0
        self.frame = str(self.options.get("frame", "manus-yup-lh"))
        self.hands = str(self.options.get("hands", "right"))
        self.ergonomics = truthy(self.options.get("ergonomics", True))
        self.bad_every = int(self.options.get("bad_every", 0))
        self.sent: list[int] = []
        self.bad_sent = 0

    def line(self, k: int) -> tuple[str, str]:
        """(ergonomics line, skeleton line) of tick k."""
        hands = ("left", "right") if self.hands == "both" else (self.hands,)
        fields: list[str] = []
        ergo = np.zeros(40)
        for side in hands:
            wrist, nodes, flex = emulated_hand(k, self.rate, side)
            fields += self._skeleton(wrist, nodes, side)
            start = 0 if side == "left" else 20
            ergo[start:start + 20] = np.degrees(flex).ravel()
        return ",".join(repr(float(v)) for v in ergo), ",".join(fields)

    def _skeleton(self, wrist: np.ndarray, nodes: np.ndarray, side: str) -> list[str]:
        glove = "0x1a2b3c4d" if side == "right" else "0x5e6f7a8b"
        if self.frame == "operator":
            x = nodes.copy()
            x[0] = wrist[:3]
            fields = [glove]
            for i, p in enumerate(x):
                q = (wrist[4], wrist[5], wrist[6], wrist[3]) if i == 0 else (0.0, 0.0, 0.0, 1.0)
                fields += [repr(float(v)) for v in (*p, *q)]
            return fields
        return sdk_line_fields(wrist, nodes, self.frame, glove)

    def _bad(self, n: int) -> str:
        kind = n % 3
        if kind == 0:
            return "1.0,2.0,3.0"
        _, skeleton = self.line(0)
        fields = skeleton.split(",")
        fields[5] = "abc" if kind == 1 else "nan"
        return ",".join(fields)

    def _run(self) -> None:
        k = 0
        next_t = time.monotonic()
        while not self._stop.is_set() and (self.frames is None or k < self.frames):
            ergo, skeleton = self.line(k)
            if self.ergonomics and not self._send(ergo):
                return
            if not self._send(skeleton):
                return
            self.sent.append(k)
            k += 1
            if self.bad_every and k % self.bad_every == 0:
                if not self._send(self._bad(self.bad_sent)):
                    return
                self.bad_sent += 1
            next_t += 1.0 / self.rate
            # no burst after a wait for the first reader: a device streams at its rate, it does not catch up
            next_t = max(next_t, time.monotonic() - 0.5 / self.rate)
            time.sleep(max(0.0, next_t - time.monotonic()))


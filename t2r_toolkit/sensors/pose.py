"""Object pose sources (FoundationPose): a ZMQ stream and a folder of ``ob_in_cam/*.txt`` files.

Both fuse the tracker's ``T_cam_obj`` with the ``T_world_cam`` calibration into
``ObjectPoseFrame(pose=T_world_obj)`` as ``[x y z qw qx qy qz]``. A matrix that is not a rigid
transform (NaN, rotation not orthonormal within ``rigid_tol``, det != +1, last row != 0 0 0 1)
is counted in ``stats`` under ``"not a rigid transform"`` and skipped.

Stream message (``pose:tcp://HOST:PORT``), one ZMQ frame, either text or binary:
- text: whitespace- or comma-separated numbers: ``m00 .. m33`` (16, row-major ``ob_in_cam``),
  ``frame_id m00 .. m33`` (17) or ``frame_id t_device m00 .. m33`` (18, t_device in seconds);
- binary: 128 bytes (16 little-endian float64) or 144 bytes (int64 frame id, float64 t_device,
  16 float64).
A frame id that repeats or goes back is counted (duplicates / out_of_order) and dropped, unless it starts a
run of frames in order (a tracker restart, or one wild id before): then the driver follows the new ids
(`Driver.in_order`). Messages over ``max_message`` bytes (64 KiB) are refused by ZMQ (`zmq_link`).
"""

from __future__ import annotations

import json
import logging
import math
import re
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.sensors.base import Driver, Emulator, SensorError, ZmqPushEmulator, truthy
from t2r_toolkit.sensors.zmq_link import ZmqReceiver, socket_options
from t2r_toolkit.types import ObjectPoseFrame

log = logging.getLogger(__name__)

NOT_RIGID = "not a rigid transform"
_BINARY = struct.Struct("<qd16d")


# -- rigid-transform helpers (4x4 <-> 7-vector [x y z qw qx qy qz]) ----------------------------------
def matrix_to_wxyz(R: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion wxyz with qw >= 0 of a (3, 3) rotation matrix."""
    m = np.asarray(R, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a wxyz quaternion (normalised first)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def pose_to_matrix(pose: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous transform of a 7-vector pose [x y z qw qx qy qz]."""
    T = np.eye(4)
    T[:3, :3] = wxyz_to_matrix(pose[3:7])
    T[:3, 3] = pose[:3]
    return T


def matrix_to_pose(T: np.ndarray) -> np.ndarray:
    """(7,) [x y z qw qx qy qz] of a (4, 4) rigid transform."""
    return np.concatenate([np.asarray(T, dtype=np.float64)[:3, 3], matrix_to_wxyz(T[:3, :3])])


def rigid_error(T: np.ndarray) -> str | None:
    """Why a (4, 4) matrix is not a rigid transform (within 1e-4), or None when it is."""
    return _rigid_error(T, 1e-4)


def _rigid_error(T: np.ndarray, tol: float) -> str | None:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        return f"shape {T.shape}, expected (4, 4)"
    if not np.isfinite(T).all():
        return "non-finite values"
    if np.abs(T[3] - [0, 0, 0, 1]).max() > tol:
        return f"last row {T[3].tolist()}, expected [0, 0, 0, 1]"
    R = T[:3, :3]
    ortho = np.abs(R.T @ R - np.eye(3)).max()
    if ortho > tol:
        return f"rotation not orthonormal (|R^T R - I| = {ortho:.2g})"
    if np.linalg.det(R) < 0:
        return "rotation is a reflection (det < 0)"
    return None


def load_transform(value: Any, name: str = "T_world_cam") -> np.ndarray:
    """A (4, 4) rigid transform from an array, a 7-vector pose, or a .txt/.npy/.json file."""
    source = value
    if isinstance(value, (str, Path)):
        path = Path(value)
        if not path.exists():
            raise SensorError(f"{name}: no such file {str(path)!r}")
        try:
            if path.suffix == ".npy":
                value = np.load(path)
            elif path.suffix == ".json":
                value = json.loads(path.read_text())
                if isinstance(value, dict):
                    if name not in value:
                        raise SensorError(f"{path}: no key {name!r}; keys: {', '.join(value)}")
                    value = value[name]
            else:
                value = np.loadtxt(path)
        except (OSError, ValueError) as exc:
            raise SensorError(f"{path}: cannot read {name}: {exc}") from None
    T = np.asarray(value, dtype=np.float64)
    if T.shape == (7,):
        T = pose_to_matrix(T)
    elif T.size == 16:
        T = T.reshape(4, 4)
    problem = _rigid_error(T, 1e-4) if T.shape == (4, 4) else f"shape {T.shape}, expected (4, 4) or (7,)"
    if problem:
        raise SensorError(f"{name} from {source!r}: not a rigid transform: {problem}")
    return T


class _PoseFusion:
    """Shared by both drivers: T_world_cam option, rigid check, fusion into an ObjectPoseFrame."""

    def _setup_fusion(self, options: dict[str, Any]) -> None:
        T = options.get("T_world_cam")
        self.T_world_cam = np.eye(4) if T is None else load_transform(T)
        self.rigid_tol = float(options.get("rigid_tol", 1e-4))
        self.object_id = str(options.get("object_id", "object"))

    def _fuse(self, T_cam_obj: np.ndarray, t_device: float, t_host: float) -> ObjectPoseFrame | None:
        problem = _rigid_error(T_cam_obj, self.rigid_tol)
        if problem:
            self.stats.count(NOT_RIGID, "corrupt")  # type: ignore[attr-defined]
            log.debug("%s: skipped pose: %s", self.uri, problem)  # type: ignore[attr-defined]
            return None
        T = self.T_world_cam @ T_cam_obj
        return ObjectPoseFrame(t_device=t_device, t_host=t_host, pose=matrix_to_pose(T), object_id=self.object_id)


def parse_pose_message(data: bytes) -> tuple[float, float, np.ndarray]:
    """(frame_id or NaN, t_device or NaN, (4, 4) ob_in_cam) of one stream message; ValueError if malformed."""
    try:
        text = data.decode("ascii")
        values = [float(v) for v in re.split(r"[\s,]+", text.strip()) if v]
    except (UnicodeDecodeError, ValueError):
        values = None
    if values is None:
        if len(data) == 128:
            return math.nan, math.nan, np.frombuffer(data, "<f8").reshape(4, 4).copy()
        if len(data) == _BINARY.size:
            fields = _BINARY.unpack(data)
            return float(fields[0]), fields[1], np.array(fields[2:]).reshape(4, 4)
        raise ValueError(f"{len(data)}-byte binary message, expected 128 or {_BINARY.size}")
    if len(values) not in (16, 17, 18):
        raise ValueError(f"{len(values)} numbers, expected 16, 17 or 18")
    head, matrix = values[:-16], np.array(values[-16:]).reshape(4, 4)
    return (head[0] if head else math.nan), (head[1] if len(head) > 1 else math.nan), matrix


class PoseStreamDriver(_PoseFusion, Driver):
    """``pose:tcp://HOST:PORT``: FoundationPose poses over ZMQ (PULL connecting by default).

    Options: ``T_world_cam`` (4x4, 7-vector or file), ``object_id``, ``rigid_tol`` (1e-4),
    ``socket`` (``pull`` or ``sub``), ``bind`` (False: connect to the tracker's bound socket),
    ``conflate`` (False), ``idle_timeout`` [s] (None: wait forever; else `DeviceGone` after
    that long without a message), ``max_message`` [bytes] (65536).
    """

    scheme = "pose"
    kind = "object_pose"
    emulator = "t2r_toolkit.sensors.pose:PoseEmulator"

    def __init__(self, target: str, **options: Any):
        super().__init__(target, **options)
        self._setup_fusion(options)
        self._link = ZmqReceiver(target, self.uri, self.stats, **socket_options(self.uri, options))

    def _open_device(self) -> None:
        self._link.open()
        self.reset_order()

    def _close_device(self) -> None:
        self._link.close()

    def _read(self, timeout: float | None) -> ObjectPoseFrame | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            data = self._link.recv(deadline)
            if data is None:
                return None
            t_host = time.time()
            self.stats.bytes += len(data)
            try:
                frame_id, t_device, matrix = parse_pose_message(data)
            except ValueError as exc:
                self.stats.count("malformed message", "corrupt")
                log.debug("%s: malformed pose message: %s", self.uri, exc)
                continue
            # the frame id orders the stream; the device clock only where no id is sent
            if not (self.in_order(frame_id, "frame id") if not math.isnan(frame_id)
                    else self.in_order(t_device, "device clock")):
                continue
            frame = self._fuse(matrix, t_device, t_host)
            if frame is not None:
                return frame

    def accept(self, frame: ObjectPoseFrame, stream: str = "") -> bool:
        return True  # ordered in `_read`, where the frame id is known


class PoseDirDriver(_PoseFusion, Driver):
    """``pose-dir:FOLDER``: FoundationPose ``ob_in_cam/*.txt`` (np.savetxt 4x4), one file per frame id.

    FOLDER may be the ``ob_in_cam`` folder or its parent. Files are read in frame-id order
    (numeric stems by value, others by name); ``t_device = start + frame_id / rate`` with
    ``rate`` (30 Hz) and ``start`` (0 s) options; a non-numeric stem counts as its index.
    ``follow=True`` waits for new files (a live tracker; a file is read once unchanged for ``settle``
    seconds, 0.02), otherwise iteration ends after the last.
    ``realtime=True`` paces the files at ``rate``.
    """

    scheme = "pose-dir"
    kind = "object_pose"
    emulator = "t2r_toolkit.sensors.pose:PoseDirEmulator"

    def __init__(self, target: str, **options: Any):
        super().__init__(target, **options)
        self._setup_fusion(options)
        self.rate = float(options.get("rate", 30.0))
        if not self.rate > 0:
            raise SensorError(f"{self.uri}: rate must be positive, got {self.rate}")
        self.start = float(options.get("start", 0.0))
        self.follow = truthy(options.get("follow", False))
        self.realtime = truthy(options.get("realtime", False))
        self.poll_interval = float(options.get("poll_interval", 0.05))
        self.settle = float(options.get("settle", 0.02))
        self._seen: set[str] = set()
        self._queue: list[Path] = []
        self._next_wall = 0.0

    def _open_device(self) -> None:
        folder = Path(self.target)
        if (folder / "ob_in_cam").is_dir():
            folder = folder / "ob_in_cam"
        if not folder.is_dir():
            raise SensorError(f"{self.uri}: no such folder {str(folder)!r}")
        self.folder = folder
        self._seen.clear()
        self._queue = []
        self._next_wall = time.monotonic()

    def _close_device(self) -> None:
        self._queue = []

    def _scan(self) -> None:
        new = [p for p in self.folder.glob("*.txt") if p.name not in self._seen]
        if self.follow:  # a tracker may be writing the newest file: take it once it has settled
            settled = time.time() - self.settle
            new = [p for p in new if _mtime(p) <= settled]
        for p in new:
            self._seen.add(p.name)
        self._queue = sorted(self._queue + new, key=_frame_key)

    def _read(self, timeout: float | None) -> ObjectPoseFrame | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if not self._queue:
                self._scan()
            if not self._queue:
                if not self.follow:
                    raise StopIteration
                if deadline is not None and time.monotonic() >= deadline:
                    return None
                time.sleep(self.poll_interval)
                continue
            if self.realtime:
                wait = self._next_wall - time.monotonic()
                if deadline is not None and wait > deadline - time.monotonic():
                    time.sleep(max(0.0, deadline - time.monotonic()))
                    return None
                if wait > 0:
                    time.sleep(wait)
                self._next_wall = max(self._next_wall, time.monotonic() - 1.0 / self.rate) + 1.0 / self.rate
            path = self._queue.pop(0)
            frame_id = _frame_key(path)[0]
            if frame_id == math.inf:  # non-numeric stem: its order among the files seen so far
                frame_id = float(sorted(self._seen).index(path.name))
            try:
                text = path.read_text()
                matrix = np.loadtxt(text.splitlines()).reshape(4, 4)
            except (OSError, ValueError) as exc:
                self.stats.count("unreadable pose file", "corrupt")
                log.debug("%s: %s: %s", self.uri, path.name, exc)
                continue
            self.stats.bytes += len(text)
            frame = self._fuse(matrix, self.start + frame_id / self.rate, time.time())
            if frame is not None:
                return frame


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:  # removed meanwhile
        return math.inf


def _frame_key(path: Path) -> tuple[float, str]:
    try:
        return float(int(path.stem)), path.name
    except ValueError:
        return math.inf, path.name


# -- emulators ------------------------------------------------------------------------------------
def emulated_T_cam_obj(k: int, rate: float = 30.0) -> np.ndarray:
    """(4, 4) the k-th pose the emulators send: an object turning and sliding 0.5 m in front of the camera."""
    t = k / rate
    angle = 0.6 * math.sin(0.9 * t)
    axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    q = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
    T = pose_to_matrix(np.concatenate([[0.05 * math.sin(t), 0.03 * math.cos(0.7 * t), 0.5], q]))
    return T


def write_pose_dir(folder: str | Path, poses: list[np.ndarray] | None = None, *, frames: int = 30,
                   start_id: int = 0, digits: int = 6) -> Path:
    """Write FoundationPose-style ``folder/ob_in_cam/{id:06d}.txt`` files (np.savetxt 4x4); returns that folder."""
    out = Path(folder) / "ob_in_cam"
    out.mkdir(parents=True, exist_ok=True)
    poses = poses if poses is not None else [emulated_T_cam_obj(k) for k in range(frames)]
    for i, T in enumerate(poses):
        np.savetxt(out / f"{start_id + i:0{digits}d}.txt", np.asarray(T, dtype=np.float64).reshape(4, 4))
    return out


class PoseEmulator(ZmqPushEmulator):
    """A FoundationPose stand-in: PUSH bound to ``tcp://127.0.0.1:PORT`` (0 = a free port) at ``rate`` Hz.

    Sends text ``frame_id t_device m00 .. m33`` of `emulated_T_cam_obj`; options ``port`` (0),
    ``bad`` ({frame_index: "nan" | "shear" | "garbage"}) replaces those frames by invalid ones.
    ``sent`` lists (frame_id, T_cam_obj) of the valid frames.
    """

    def __init__(self, **kw: Any):
        super().__init__(**kw)
        self.rate = self.rate or 30.0
        self.bad: dict[int, str] = dict(self.options.get("bad", {}))
        self.sent: list[tuple[int, np.ndarray]] = []

    def message(self, k: int) -> bytes:
        T = emulated_T_cam_obj(k, self.rate or 30.0)
        kind = self.bad.get(k)
        if kind == "nan":
            T = T.copy()
            T[1, 2] = math.nan
        elif kind == "shear":
            T = T.copy()
            T[0, 1] += 0.2
        elif kind == "garbage":
            return b"not a pose"
        return (f"{k} {time.time()!r} " + " ".join(repr(float(v)) for v in T.ravel())).encode()

    def _run(self) -> None:
        k = 0
        period = 1.0 / self.rate
        next_t = time.monotonic()
        while not self._stop.is_set() and (self.frames is None or k < self.frames):
            if not self._send(self.message(k)):
                return
            if k not in self.bad:
                self.sent.append((k, emulated_T_cam_obj(k, self.rate)))
            k += 1
            next_t += period
            # no burst after a wait for the first reader: a device streams at its rate, it does not catch up
            next_t = max(next_t, time.monotonic() - 0.5 / self.rate)
            time.sleep(max(0.0, next_t - time.monotonic()))

class PoseDirEmulator(Emulator):
    """A FoundationPose run writing ``ob_in_cam/{id:06d}.txt`` at ``rate`` Hz (30) into ``folder`` (a new temp dir).

    ``start()`` returns the folder a ``pose-dir:`` driver opens (with ``follow=true`` while it runs).
    """

    transport = "dir"

    def __init__(self, **kw: Any):
        super().__init__(**kw)
        self.rate = self.rate or 30.0
        self.folder = self.options.get("folder")
        self.written = 0
        self._tmp: Any = None

    def start(self) -> str:
        import tempfile

        if self.folder is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="t2r-pose-dir-")
            self.folder = self._tmp.name
        out = Path(self.folder) / "ob_in_cam"
        out.mkdir(parents=True, exist_ok=True)
        self._start_thread(self._run, out)
        return str(out)

    def _run(self, out: Path) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set() and (self.frames is None or self.written < self.frames):
            k = self.written
            tmp = out / f".{k:06d}.tmp"
            np.savetxt(tmp, emulated_T_cam_obj(k, self.rate))
            tmp.rename(out / f"{k:06d}.txt")  # appears complete, never half-written
            self.written += 1
            next_t = max(next_t + 1.0 / self.rate, time.monotonic() - 0.5 / self.rate)
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def stop(self) -> None:
        self._stop_thread()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

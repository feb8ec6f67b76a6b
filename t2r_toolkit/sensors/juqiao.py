"""The Juqiao tactile glove: 256 taxel slots at 100 Hz over USB-CDC serial (921600 baud).

Wire format: every sample is two packets, each ``AA 55 03 99`` + order byte + sensor-type byte:
order 0x01 is 134 bytes (6 header + 128 pressure bytes, slots 1-128), order 0x02 is 150 bytes
(6 header + 128 pressure bytes, slots 129-256, + the IMU quaternion as 4 float32 LE, w x y z).
Pressure bytes can be anything, the sync pattern included, so `JuqiaoParser` locks onto the cadence:

- **Acquiring lock** (at start, after garbage): a sync is a packet start only if its order and type bytes
  are valid and a second valid header follows exactly 134 (order 1) or 150 (order 2) bytes later.
  Everything skipped meanwhile is counted under ``errors["garbage bytes"]``; regaining a lost lock
  counts one ``resyncs``.
- **While locked**, the packet at the expected position is taken as soon as its bytes are complete,
  without waiting for the next header (no added latency), unless there is evidence that it was cut
  short: (a) a complete valid header lies inside it -> it is rejected (``corrupt``, "truncated packet")
  and decoding resumes at that header; (b) the bytes that follow it have arrived, are not a sync, and
  a sync starts in its last 5 bytes -> rejected the same way. Otherwise bytes after it that are not a
  sync mean garbage followed a good packet: the packet is kept, the lock is lost ("lost sync") and
  re-acquired after the garbage. A valid sync with an invalid order/type byte where a packet must
  start is ``corrupt`` ("bad packet header").
- **Halves**: a 0x01 half waits for the 0x02 half of the same sensor type (types are paired
  independently, so two gloves may interleave on one stream). An 0x02 without its 0x01, an 0x01
  replaced by another 0x01 and any half still waiting when the lock is lost are each one ``dropped``
  ("unmatched 0x01 half" / "unmatched 0x02 half").

Decoding an intact stream never depends on how it is split into `feed` calls. Known limits, all
needing a damaged stream (there is no checksum): a packet cut short and followed by garbage instead of
the next packet is taken with the garbage as its last bytes; a packet cut by 1-5 bytes whose end is
the end of a `feed` chunk is taken with those bytes wrong (rule (b) needs the following bytes); a lone
0x01 half followed by a lone 0x02 half pair up; and pressure data that contains a complete valid header
(``AA 55 03 99``, 0x01/0x02, 0x01-0x05: ~1e-13 per position for real data) makes its packet look cut.
The device sends no clock: ``t_device`` is NaN.
"""

from __future__ import annotations

import math
import struct
from typing import Any, ClassVar

import numpy as np

from t2r_toolkit.sensors.serial import PtyEmulator, SerialDriver
from t2r_toolkit.types import DriverStats, TaxelFrame

SYNC = b"\xaa\x55\x03\x99"
HEADER = 6
"""[bytes] sync + order + sensor type."""
PRESSURE = 128
"""[bytes] pressure bytes per packet."""
LENGTH = {1: HEADER + PRESSURE, 2: HEADER + PRESSURE + 16}
"""order byte -> packet length [bytes]: 134 and 150."""
SENSOR_TYPES = frozenset(range(1, 6))
"""0x01 left hand, 0x02 right hand, 0x03 left foot, 0x04 right foot, 0x05 whole body."""
TAXELS = 2 * PRESSURE
_IMU = struct.Struct("<4f")
_GARBAGE = "garbage bytes"


def encode_packets(taxels: np.ndarray, imu_wxyz: Any, sensor_type: int = 2) -> tuple[bytes, bytes]:
    """The two packets of one sample: taxels (256,) uint8 (slot i+1 at index i), imu_wxyz (4,) -> float32."""
    taxels = np.asarray(taxels)
    if taxels.shape != (TAXELS,) or taxels.dtype != np.uint8:
        raise ValueError(f"taxels must be (256,) uint8, got {taxels.shape} {taxels.dtype}")
    if sensor_type not in SENSOR_TYPES:
        raise ValueError(f"sensor_type must be 1-5, got {sensor_type}")
    first = SYNC + bytes((1, sensor_type)) + taxels[:PRESSURE].tobytes()
    second = SYNC + bytes((2, sensor_type)) + taxels[PRESSURE:].tobytes() + _IMU.pack(*np.asarray(imu_wxyz, float))
    return first, second


def encode_sample(taxels: np.ndarray, imu_wxyz: Any, sensor_type: int = 2) -> bytes:
    """One sample as the glove sends it (284 bytes); the inverse of `JuqiaoParser.feed`."""
    return b"".join(encode_packets(taxels, imu_wxyz, sensor_type))


class JuqiaoParser:
    """Incremental, pure decoder of the glove's byte stream (rules in the module docstring).

    ``feed(data)`` returns the `TaxelFrame`s completed by ``data`` (taxels (256,) uint8, writable;
    imu_wxyz (4,) float64 holding the float32 values exactly); problems are counted in ``stats``
    (``dropped``, ``corrupt``, ``resyncs``, ``errors``; it never counts ``frames`` or ``bytes``).
    """

    def __init__(self, stats: DriverStats | None = None):
        self.stats = stats if stats is not None else DriverStats()
        self._buf = bytearray()
        self._locked = False
        self._lost = False  # a lock was held and lost: the next lock is a resync
        self._pending: dict[int, bytearray] = {}  # sensor type -> pressure bytes of its 0x01 half

    @property
    def locked(self) -> bool:
        return self._locked

    def feed(self, data: bytes, t_host: float = math.nan) -> list[TaxelFrame]:
        """Decode ``data`` (any split of the stream); ``t_host`` [s] is stamped on the frames it completes."""
        buf = self._buf
        buf += data
        n = len(buf)
        out: list[TaxelFrame] = []
        garbage = 0
        pos = 0
        while True:
            if not self._locked:
                start = pos
                pos = self._acquire(buf, pos, n)
                garbage += pos - start
                if not self._locked:
                    break
            if n - pos < HEADER:
                head = buf[pos:pos + 4]
                if head != SYNC[:len(head)]:
                    self._unlock("lost sync", None)
                    continue
                break
            order, stype = buf[pos + 4], buf[pos + 5]
            if buf[pos:pos + 4] != SYNC or order not in LENGTH or stype not in SENSOR_TYPES:
                if buf[pos:pos + 4] == SYNC:
                    self._unlock("bad packet header", "corrupt")
                    pos += 1
                    garbage += 1
                else:
                    self._unlock("lost sync", None)
                continue
            end = pos + LENGTH[order]
            if n < end:
                break
            cut = self._cut_at(buf, pos, end, n)
            if cut == -2:  # up to 3 more bytes decide
                break
            if cut >= 0:
                self._unlock("truncated packet", "corrupt")
                garbage += cut - pos
                pos = cut
                continue
            self._take(buf, pos, order, stype, out, t_host)
            pos = end
        del buf[:pos]
        if garbage:
            errors = self.stats.errors
            errors[_GARBAGE] = errors.get(_GARBAGE, 0) + garbage
            self.stats.last_error = _GARBAGE
        return out

    def _acquire(self, buf: bytearray, pos: int, n: int) -> int:
        """Skip to the next packet start confirmed by the cadence (sets the lock) or as far as is safe."""
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                return max(pos, n - 3)  # the last 3 bytes may begin a sync
            if n - i < HEADER:
                return i
            order, stype = buf[i + 4], buf[i + 5]
            if order in LENGTH and stype in SENSOR_TYPES:
                nxt = i + LENGTH[order]
                if n < nxt + HEADER:
                    return i
                if buf[nxt:nxt + 4] == SYNC and buf[nxt + 4] in LENGTH and buf[nxt + 5] in SENSOR_TYPES:
                    self._locked = True
                    if self._lost:
                        self._lost = False
                        self.stats.resyncs += 1
                    return i
            pos = i + 1

    @staticmethod
    def _cut_at(buf: bytearray, pos: int, end: int, n: int) -> int:
        """Where the packet ``buf[pos:end]`` was cut short (the next packet's start), -1 if intact, -2 if unsure yet."""
        j = buf.find(SYNC, pos + HEADER, end)
        while j >= 0:
            if j + HEADER <= end and buf[j + 4] in LENGTH and buf[j + 5] in SENSOR_TYPES:
                return j
            j = buf.find(SYNC, j + 1, end)
        tail = buf[end:end + 4]
        if tail == SYNC[:len(tail)]:
            return -1
        unsure = False  # a sync may start in the last 5 bytes, its end not here yet
        for j in range(end - 5, end):
            have = buf[j:j + 4]
            if have == SYNC[:len(have)]:
                if len(have) == 4:
                    return j
                unsure = True
        return -2 if unsure else -1

    def _unlock(self, reason: str, attr: str | None) -> None:
        self.stats.count(reason, attr)
        self._locked = False
        self._lost = True
        for _ in self._pending:
            self.stats.count("unmatched 0x01 half", "dropped")
        self._pending.clear()

    def _take(self, buf: bytearray, pos: int, order: int, stype: int, out: list[TaxelFrame], t_host: float) -> None:
        pressure = buf[pos + HEADER:pos + HEADER + PRESSURE]
        if order == 1:
            if stype in self._pending:
                self.stats.count("unmatched 0x01 half", "dropped")
            self._pending[stype] = pressure
            return
        first = self._pending.pop(stype, None)
        if first is None:
            self.stats.count("unmatched 0x02 half", "dropped")
            return
        first += pressure
        taxels = np.frombuffer(first, dtype=np.uint8)
        imu = np.array(_IMU.unpack_from(buf, pos + HEADER + PRESSURE))
        out.append(TaxelFrame(t_device=math.nan, t_host=t_host, taxels=taxels, sensor_type=stype, imu_wxyz=imu))


class JuqiaoDriver(SerialDriver):
    """``juqiao:/dev/ttyACM0``: the Juqiao glove on a serial port -> `TaxelFrame` (t_device NaN).

    Options: ``baud`` (921600; older units 1000000), ``read_timeout`` [s] (0.05), as keywords or in
    the query string (``juqiao:/dev/ttyACM0?baud=1000000``).
    """

    scheme = "juqiao"
    kind = "glove"
    emulator = "t2r_toolkit.sensors.juqiao:JuqiaoEmulator"
    default_baud = 921600

    def _reset(self) -> None:
        self._parser = JuqiaoParser(self.stats)

    def _decode(self, data: bytes, t_host: float) -> list[TaxelFrame]:
        return self._parser.feed(data, t_host)


# -- emulator -----------------------------------------------------------------------------------------
# The right glove as the vendor sheet lists it (1-based slots); the layout file juqiao_right.toml is the
# authority on regions, this is only what the emulator presses. The sheet lists 137 slots, not 162.
RIGHT_FINGERS = {  # 12 taxels: 4 rows (tip row first) x 3 columns
    "thumb": (240, 239, 238, 256, 255, 254, 16, 15, 14, 32, 31, 30),
    "index": (237, 236, 235, 253, 252, 251, 13, 12, 11, 29, 28, 27),
    "middle": (234, 233, 232, 250, 249, 248, 10, 9, 8, 26, 25, 24),
    "ring": (231, 230, 229, 247, 246, 245, 7, 6, 5, 23, 22, 21),
    "little": (228, 227, 226, 244, 243, 242, 4, 3, 2, 20, 19, 18),
}
RIGHT_BEND = (47, 44, 41, 38, 35)
"""Bend sensors, thumb..little."""
RIGHT_PALM_ROWS = tuple(tuple(range(a, b - 1, -1)) for a, b in ((61, 50), (80, 66), (96, 82), (112, 98), (128, 114)))
"""Palm rows from the fingers towards the wrist, each from the thumb side."""
RIGHT_SLOTS = tuple(sorted({*sum(RIGHT_FINGERS.values(), ()), *RIGHT_BEND, *sum(RIGHT_PALM_ROWS, ())}))
"""Every real sensor of the right glove (1-based)."""
FAKE_SYNC_SLOTS = ((50, 51, 52, 53, 54), (230, 231, 232, 233, 234))
"""``aa_in_data``: consecutive real slots (one run per packet) that get AA 55 03 99 07."""


def _idx(slots: tuple[int, ...]) -> np.ndarray:
    return np.asarray(slots) - 1


class JuqiaoEmulator(PtyEmulator):
    """A right Juqiao glove on a pty: grasps that close and open over 4 s cycles, seeded, 100 Hz.

    Odd cycles are a pinch (thumb and index tips), even ones a power grasp (every finger and the palm);
    each real taxel has its own gain and a few counts of noise; only `RIGHT_SLOTS` are ever non-zero;
    firm presses reach 170 = 0xAA. The IMU rocks slowly. Options, for tests:
    ``garbage_every=N`` writes 1-40 random bytes before every N-th sample (every other burst starts
    like a packet header, as a cut packet would); ``drop_half_every=N`` sends only the 0x02 half of
    every N-th sample; ``aa_in_data=True`` puts the sync pattern (and more 0xAA) in every sample's
    pressure bytes. ``sent`` lists the k of every sample sent whole; `sample(k)` regenerates it.
    """

    OPTIONS: ClassVar[tuple[str, ...]] = ("garbage_every", "drop_half_every", "aa_in_data")
    CYCLE: ClassVar[float] = 4.0
    """[s] one grasp: close, hold, open, rest."""
    NOMINAL_RATE: ClassVar[float] = 100.0
    """[Hz] the pattern's time base, so sample k is the same whatever ``rate`` streams it."""

    def __init__(self, **kw: Any):
        super().__init__(**kw)
        self.garbage_every = int(self.options.get("garbage_every", 0))
        self.drop_half_every = int(self.options.get("drop_half_every", 0))
        self.aa_in_data = str(self.options.get("aa_in_data", False)).lower() in ("1", "true", "yes")
        self.sensor_type = 2
        rng = np.random.default_rng(self.seed)
        self._real = _idx(RIGHT_SLOTS)
        self._gain = np.zeros(TAXELS)
        self._gain[self._real] = rng.uniform(0.4, 1.0, len(self._real))
        self._delay = rng.uniform(0.0, 0.25, 5)  # [s] finger closing order jitter
        self._axis = rng.normal(size=3)
        self._axis /= np.linalg.norm(self._axis)

    def _envelope(self, t: float) -> float:
        """0..1 over a cycle: rest 0-0.6 s, close 0.6-1.2 s, hold to 2.6 s, open to 3.2 s."""
        s = t % self.CYCLE
        rise = min(max((s - 0.6) / 0.6, 0.0), 1.0)
        fall = min(max((3.2 - s) / 0.6, 0.0), 1.0)
        x = min(rise, fall)
        return x * x * (3 - 2 * x)

    def sample(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(taxels (256,) uint8, imu_wxyz (4,) float32) of sample k."""
        t = k / self.NOMINAL_RATE
        pinch = int(t // self.CYCLE) % 2 == 1
        load = np.zeros(TAXELS)
        for f, slots in enumerate(RIGHT_FINGERS.values()):
            e = self._envelope(t - self._delay[f])
            if pinch and f > 1:
                e = 0.0
            rows = _idx(slots).reshape(4, 3)
            load[rows[:2]] = 215.0 * e  # distal rows carry the grasp
            load[rows[2:]] = (0.0 if pinch else 90.0) * e
            load[RIGHT_BEND[f] - 1] = 25.0 + 150.0 * self._envelope(t - self._delay[f])
        if not pinch:
            palm = 120.0 * self._envelope(t - 0.3)
            for r, row in enumerate(RIGHT_PALM_ROWS):
                load[_idx(row)] = palm * (1.0 - 0.12 * r)
        rng = np.random.default_rng((self.seed, k))
        noise = np.zeros(TAXELS)
        noise[self._real] = rng.integers(0, 4, len(self._real))
        taxels = np.clip(np.round(load * self._gain) + noise, 0, 255).astype(np.uint8)
        if self.aa_in_data:
            taxels[rng.choice(self._real, 6, replace=False)] = 0xAA
            for run in FAKE_SYNC_SLOTS:
                taxels[_idx(run)] = (0xAA, 0x55, 0x03, 0x99, 0x07)
        angle = 0.4 * math.sin(2 * math.pi * t / 5.0)
        imu = np.array([math.cos(angle / 2), *(math.sin(angle / 2) * self._axis)], dtype=np.float32)
        return taxels, imu

    def _chunk(self, k: int) -> bytes:
        first, second = encode_packets(*self.sample(k), self.sensor_type)
        parts = []
        if self.garbage_every and (k + 1) % self.garbage_every == 0:
            rng = np.random.default_rng((self.seed, k, 1))
            junk = rng.integers(0, 256, int(rng.integers(1, 41)), dtype=np.uint8).tobytes()
            parts.append(SYNC + bytes((1, self.sensor_type)) + junk if (k + 1) // self.garbage_every % 2 else junk)
        if self.drop_half_every and (k + 1) % self.drop_half_every == 0:
            parts.append(second)
        else:
            parts += (first, second)
            self.sent.append(k)
        return b"".join(parts)

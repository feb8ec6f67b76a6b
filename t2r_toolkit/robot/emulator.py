"""A Dynamixel bus on a pseudo-terminal: X-series motors that answer Protocol 2.0 as the real ones do.

    with DynamixelBusEmulator.for_hand(spec) as port:     # "/dev/pts/5"
        ...  # dynamixel:/dev/pts/5 drives it through dynamixel-sdk

Each motor keeps an X-series control table (`t2r_toolkit.robot.protocol`): EEPROM writable only with torque
off, goal position limited to the position limits in position mode, goal current to the current limit.
With torque on, the position follows the goal with a first-order lag (time constant ``tau_s``), advanced to the
arrival time of every packet; an obstacle (`block`) stops a motor at a position, so its goal stays ahead of it
and the present current rises until it reaches the current ceiling (Goal Current in current-based position
mode). Faults, each from a time after `start`: a motor that neither hears nor answers the bus (``silent``, a cut
cable), status packets with a wrong CRC (``corrupt``), a present current past the limit (``overcurrent``).
Every accepted write is logged (`writes`, `goals`), so tests check what reached the wire.
"""

from __future__ import annotations

import json
import logging
import math
import os
import select
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from t2r_toolkit.robot import protocol as p
from t2r_toolkit.sensors.base import Emulator

if TYPE_CHECKING:
    from t2r_toolkit.hands.spec import HandSpec

log = logging.getLogger(__name__)

FAULTS = ("silent", "corrupt", "overcurrent")


@dataclass(frozen=True)
class WriteRecord:
    """One write a motor accepted: `time.monotonic` [s], motor id, control-table field address, value."""

    t: float
    id: int
    address: int
    value: int


class Motor:
    """One emulated X-series motor: its control table and its position [ticks] as a float."""

    def __init__(self, motor_id: int, *, model: int, position: float, current_per_tick: float):
        self.id = motor_id
        self.table = bytearray(p.TABLE_SIZE)
        for field, value in ((p.MODEL_NUMBER, model), (p.FIRMWARE_VERSION, 52), (p.ID, motor_id),
                             (p.BAUD_RATE, p.BAUD_RATES[4_000_000]), (p.RETURN_DELAY_TIME, 250),
                             (p.OPERATING_MODE, 3), (p.CURRENT_LIMIT, 1750),
                             (p.MAX_POSITION_LIMIT, p.TICKS_PER_REV - 1), (p.MIN_POSITION_LIMIT, 0),
                             (p.STATUS_RETURN_LEVEL, 2), (p.POSITION_P_GAIN, 800), (p.GOAL_CURRENT, 1750),
                             (p.PRESENT_INPUT_VOLTAGE, 120), (p.PRESENT_TEMPERATURE, 31)):
            self.set(field, value)
        self.position = float(position)
        self.velocity = 0.0
        self.current = 0.0
        self.block: float | None = None
        self.current_per_tick = current_per_tick
        self.overcurrent = False
        self.set(p.GOAL_POSITION, round(position))
        self._publish()

    def get(self, field: p.Field) -> int:
        return p.unpack_value(field, self.table, field.address)

    def set(self, field: p.Field, value: int) -> None:
        self.table[field.address:field.address + field.size] = p.pack_value(field, value)

    @property
    def torque(self) -> bool:
        return bool(self.table[p.TORQUE_ENABLE.address])

    def advance(self, dt: float, tau_s: float) -> None:
        """Move ``dt`` [s] towards the goal (first-order lag), stop at an obstacle, update the present values."""
        if dt <= 0:
            return
        if not self.torque:
            self.velocity = self.current = 0.0
            self._publish()
            return
        goal = float(self.get(p.GOAL_POSITION))
        new = self.position + (goal - self.position) * (1.0 - math.exp(-dt / tau_s))
        if self.block is not None and new > self.block >= self.position - 0.5:
            new = self.block
        self.velocity = (new - self.position) / dt
        self.position = new
        ceiling = self.get(p.GOAL_CURRENT if self.get(p.OPERATING_MODE) == 5 else p.CURRENT_LIMIT)
        demand = self.current_per_tick * (goal - new)
        self.current = max(-ceiling, min(ceiling, demand))
        if self.overcurrent:
            self.current = math.copysign(2.0 * ceiling, demand or 1.0)
        self._publish()

    def _publish(self) -> None:
        self.set(p.PRESENT_POSITION, round(self.position))
        self.set(p.PRESENT_VELOCITY, round(self.velocity * 60.0 / p.TICKS_PER_REV / p.VELOCITY_UNIT_RPM))
        self.set(p.PRESENT_CURRENT, round(self.current / p.CURRENT_UNIT_MA))
        self.table[122] = int(abs(self.velocity) > 1.0)  # Moving

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if address + length > p.TABLE_SIZE or length < 1:
            return p.ERR_DATA_LENGTH, b""
        return 0, bytes(self.table[address:address + length])

    def write(self, address: int, data: bytes) -> tuple[int, list[tuple[int, int]]]:
        """Apply a write; (error number, [(address, value) of each field written])."""
        fields = [f for f in _FIELDS if address <= f.address < address + len(data)]
        if not fields or any(f.address + f.size > address + len(data) for f in fields):
            return p.ERR_DATA_LENGTH, []
        if any(not f.writable for f in fields):
            return p.ERR_ACCESS, []
        if self.torque and any(f.address < p.EEPROM_END for f in fields):
            return p.ERR_ACCESS, []
        values = [(f, p.unpack_value(f, data, f.address - address)) for f in fields]
        for f, v in values:
            error = self._check(f, v)
            if error:
                return error, []
        for f, v in values:
            if f is p.TORQUE_ENABLE and v and not self.torque:
                self.set(p.GOAL_POSITION, round(self.position))  # torque on holds the present position
            self.set(f, v)
        return 0, [(f.address, v) for f, v in values]

    def _check(self, field: p.Field, value: int) -> int:
        if field is p.GOAL_POSITION and self.get(p.OPERATING_MODE) == 3 and not (
                self.get(p.MIN_POSITION_LIMIT) <= value <= self.get(p.MAX_POSITION_LIMIT)):
            return p.ERR_DATA_LIMIT
        if field is p.GOAL_CURRENT and abs(value) > self.get(p.CURRENT_LIMIT):
            return p.ERR_DATA_LIMIT
        if field is p.OPERATING_MODE and value not in (0, 1, 3, 4, 5, 16):
            return p.ERR_DATA_RANGE
        if field is p.TORQUE_ENABLE and value not in (0, 1):
            return p.ERR_DATA_RANGE
        return 0


_FIELDS = [v for v in vars(p).values() if isinstance(v, p.Field)]


def parse_fault(text: str) -> tuple[int, float]:
    """``"5"`` or ``"5@2.5"`` -> (motor id 5, from 2.5 s after start)."""
    ident, _, after = text.partition("@")
    try:
        return int(ident), float(after) if after else 0.0
    except ValueError:
        raise ValueError(f"fault {text!r}: expected ID or ID@SECONDS, e.g. 5 or 5@2.0") from None


class DynamixelBusEmulator(Emulator):
    """Motors ``ids`` on one pty bus; see the module docstring. ``position``: start ticks (one or per id)."""

    transport: ClassVar[str] = "pty"

    def __init__(self, ids: list[int], *, position: float | list[float] = 2048.0, tau_s: float = 0.05,
                 model: int = p.XC330_M288, current_per_tick: float = 2.0,
                 faults: dict[str, dict[int, float]] | None = None, block: dict[int, float] | None = None,
                 log_path: str | Path | None = None, **kw: Any):
        super().__init__(**kw)
        starts = list(position) if isinstance(position, (list, tuple)) else [position] * len(ids)
        self.motors = {i: Motor(i, model=model, position=x, current_per_tick=current_per_tick)
                       for i, x in zip(ids, starts)}
        self.tau_s = float(tau_s)
        self._lock = threading.Lock()
        self._fds: tuple[int, int] | None = None
        self._t = self._t0 = time.monotonic()
        self.faults: dict[str, dict[int, float]] = {kind: {} for kind in FAULTS}
        for kind, items in (faults or {}).items():
            for motor_id, after in items.items():
                self.set_fault(kind, motor_id, after)
        for motor_id, ticks in (block or {}).items():
            self.block(motor_id, ticks)
        self.writes: list[WriteRecord] = []
        self.packets = 0
        self.address: str | None = None
        self._log_path = None if log_path is None else Path(log_path)
        self._log_file: Any = None

    @classmethod
    def for_hand(cls, spec: HandSpec, *, joint_angles: list[float] | None = None, **kw: Any) -> DynamixelBusEmulator:
        """The bus of ``spec``'s ``[robot]`` section, its motors at ``joint_angles`` [rad] (default: all 0)."""
        from t2r_toolkit.robot.config import robot_config

        cfg = robot_config(spec)
        q = joint_angles if joint_angles is not None else [0.0] * spec.dof
        ticks = [(off + d * a) * p.TICKS_PER_REV / (2 * math.pi)
                 for off, d, a in zip(cfg.offsets(), cfg.directions(), q)]
        return cls(cfg.ids, position=ticks, **kw)

    # -- control from tests and the CLI ------------------------------------------------------------------
    def set_fault(self, kind: str, motor_id: int, after_s: float = 0.0) -> None:
        """Start fault ``kind`` (silent, corrupt, overcurrent) on ``motor_id``, ``after_s`` [s] after `start`."""
        if kind not in FAULTS:
            raise ValueError(f"unknown fault {kind!r}; expected one of: {', '.join(FAULTS)}")
        if motor_id not in self.motors:
            raise ValueError(f"fault {kind}: no motor {motor_id} on the bus; ids: {sorted(self.motors)}")
        with self._lock:
            self.faults[kind][motor_id] = float(after_s) + (time.monotonic() - self._t0 if self._fds else 0.0)

    def clear_faults(self) -> None:
        with self._lock:
            for items in self.faults.values():
                items.clear()

    def block(self, motor_id: int, ticks: float | None) -> None:
        """Put an obstacle at ``ticks`` (the motor cannot pass it towards higher ticks); None removes it."""
        with self._lock:
            self.motors[motor_id].block = None if ticks is None else float(ticks)

    def torque(self, motor_id: int) -> bool:
        with self._lock:
            return self.motors[motor_id].torque

    def value(self, motor_id: int, field: p.Field) -> int:
        with self._lock:
            return self.motors[motor_id].get(field)

    @property
    def goals(self) -> list[WriteRecord]:
        """Every goal position a motor accepted, in arrival order."""
        with self._lock:
            return [w for w in self.writes if w.address == p.GOAL_POSITION.address]

    # -- running -----------------------------------------------------------------------------------------
    def start(self) -> str:
        path = self._open_pty()
        self._t = self._t0 = time.monotonic()
        if self._log_path is not None:
            self._log_file = open(self._log_path, "a")  # noqa: SIM115 - closed in stop()
        self._start_thread(self._run)
        return path

    def stop(self) -> None:
        self._stop_thread()
        self._close_pty()
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None

    def _run(self) -> None:
        master = self._fds[0]
        decoder = p.Decoder()
        while not self._stop.is_set():
            try:
                if not select.select([master], [], [], 0.05)[0]:
                    continue
                data = os.read(master, 4096)
            except BlockingIOError:
                continue
            except OSError as exc:
                log.debug("emulator read: %s", exc)
                return
            replies = []
            with self._lock:
                self._advance(time.monotonic())
                for packet in decoder.feed(data):
                    replies.append(self._handle(packet))
            reply = b"".join(replies)
            if reply and not self._send(master, reply):
                return

    def _send(self, fd: int, data: bytes) -> bool:
        view = memoryview(data)
        while view and not self._stop.is_set():
            try:
                if select.select([], [fd], [], 0.05)[1]:
                    view = view[os.write(fd, view):]
            except BlockingIOError:
                continue
            except OSError:
                return False
        return True

    def _advance(self, now: float) -> None:
        dt, self._t = now - self._t, now
        for motor in self.motors.values():
            motor.advance(dt, self.tau_s)
        elapsed = now - self._t0
        for motor_id, since in self.faults["overcurrent"].items():
            self.motors[motor_id].overcurrent = elapsed >= since

    def _active(self, kind: str, motor_id: int) -> bool:
        since = self.faults[kind].get(motor_id)
        return since is not None and time.monotonic() - self._t0 >= since

    # -- instructions ------------------------------------------------------------------------------------
    def _handle(self, packet: p.Packet | int) -> bytes:
        self.packets += 1
        if isinstance(packet, int):  # bad CRC: a unicast target says so, a broadcast gets no answer
            return self._status(packet, p.ERR_CRC) if packet in self.motors else b""
        ins, params, target = packet.instruction, packet.params, packet.id
        if ins == p.SYNC_WRITE:
            return self._sync_write(params)
        if ins == p.SYNC_READ:
            return self._sync_read(params)
        ids = sorted(self.motors) if target == p.BROADCAST_ID else [target] if target in self.motors else []
        ids = [i for i in ids if not self._active("silent", i)]  # a silent motor neither hears nor answers
        out = b""
        for motor_id in ids:
            motor = self.motors[motor_id]
            if ins == p.PING:
                out += self._status(motor_id, 0, p.pack_value(p.MODEL_NUMBER, motor.get(p.MODEL_NUMBER))
                                    + bytes([motor.get(p.FIRMWARE_VERSION)]))
            elif ins == p.READ and len(params) == 4 and target != p.BROADCAST_ID:
                error, data = motor.read(params[0] | params[1] << 8, params[2] | params[3] << 8)
                out += self._status(motor_id, error, data)
            elif ins == p.WRITE and len(params) >= 3:
                error = self._write(motor, params[0] | params[1] << 8, params[2:])
                out += b"" if target == p.BROADCAST_ID else self._status(motor_id, error)
            elif ins == p.REBOOT:
                motor.set(p.TORQUE_ENABLE, 0)
                out += b"" if target == p.BROADCAST_ID else self._status(motor_id, 0)
            elif target != p.BROADCAST_ID:
                out += self._status(motor_id, p.ERR_INSTRUCTION)
        return out

    def _write(self, motor: Motor, address: int, data: bytes) -> int:
        error, written = motor.write(address, data)
        now = time.monotonic()
        for field_address, value in written:
            record = WriteRecord(now, motor.id, field_address, value)
            self.writes.append(record)
            if self._log_file is not None:
                self._log_file.write(json.dumps({"t": now - self._t0, "id": motor.id, "address": field_address,
                                                 "value": value}) + "\n")
        if written and self._log_file is not None:
            self._log_file.flush()
        return error

    def _sync_write(self, params: bytes) -> bytes:
        if len(params) < 4:
            return b""
        address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        body = params[4:]
        for k in range(0, len(body) - length, length + 1):
            motor = self.motors.get(body[k])
            if motor is not None and not self._active("silent", motor.id):
                self._write(motor, address, body[k + 1:k + 1 + length])
        return b""

    def _sync_read(self, params: bytes) -> bytes:
        if len(params) < 5:
            return b""
        address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        out = b""
        for motor_id in params[4:]:
            motor = self.motors.get(motor_id)
            if motor is not None and not self._active("silent", motor_id):
                error, data = motor.read(address, length)
                out += self._status(motor_id, error, data)
        return out

    def _status(self, motor_id: int, error: int, params: bytes = b"") -> bytes:
        if self._active("silent", motor_id):
            return b""
        packet = p.status(motor_id, error, params)
        if self._active("corrupt", motor_id):
            packet = packet[:-1] + bytes([packet[-1] ^ 0x5A])
        return packet

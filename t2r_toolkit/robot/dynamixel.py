"""``dynamixel:/dev/ttyUSB0``: a hand of Dynamixel X-series motors on one Protocol 2.0 bus, via ``dynamixel-sdk``.

One cycle is one group sync write of every goal position (116, 4 bytes) and one group sync read of present
current, velocity and position (10 bytes from 126). A motor that does not answer, a status packet whose CRC
does not match and a status with the hardware-alert bit are `BusError`s naming the motor and its joint.
Angles follow the hand file's ``[robot]`` section: ``ticks = (zero_offset + direction * q) * 4096 / 2 pi``.

Options (URI query or keywords): ``baud`` (default: the hand file's ``robot.baud``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from t2r_toolkit.robot import protocol as p
from t2r_toolkit.robot.base import BusError, Robot, RobotError
from t2r_toolkit.robot.config import RobotConfig, robot_config
from t2r_toolkit.types import JointsFrame

if TYPE_CHECKING:
    from t2r_toolkit.hands.spec import HandSpec

log = logging.getLogger(__name__)

PIP_HINT = "pip install dynamixel-sdk"
PROBE_FIELDS = (("firmware", p.FIRMWARE_VERSION), ("mode", p.OPERATING_MODE), ("torque", p.TORQUE_ENABLE),
                ("position", p.PRESENT_POSITION), ("current_ma", p.PRESENT_CURRENT),
                ("voltage_v", p.PRESENT_INPUT_VOLTAGE), ("temperature_c", p.PRESENT_TEMPERATURE),
                ("hardware_error", p.HARDWARE_ERROR_STATUS))
"""What ``t2r robots probe`` reads from each motor (one read each)."""


def sdk() -> Any:
    """The ``dynamixel_sdk`` module, or a `RobotError` that says how to install it."""
    try:
        import dynamixel_sdk
    except ImportError:
        raise RobotError(f"the Dynamixel driver needs the dynamixel-sdk package: {PIP_HINT}") from None
    return dynamixel_sdk


@dataclass(frozen=True, eq=False)
class TickMap:
    """Joint angles [rad] <-> motor positions [ticks]: ``ticks = (offset + direction * q) * 4096 / 2 pi``."""

    ids: tuple[int, ...]
    offset: np.ndarray
    """(dof,) [rad]"""
    direction: np.ndarray
    """(dof,) +1 / -1"""

    @classmethod
    def from_config(cls, config: RobotConfig) -> TickMap:
        return cls(tuple(config.ids), np.array(config.offsets(), float), np.array(config.directions(), float))

    def ticks(self, q: np.ndarray) -> np.ndarray:
        """(dof,) int64 goal positions of joint angles ``q`` (dof,) [rad] (rounded to the nearest tick)."""
        return np.rint((self.offset + self.direction * np.asarray(q, float)) * p.TICKS_PER_REV / (2 * math.pi)).astype(
            np.int64)

    def angles(self, ticks: np.ndarray) -> np.ndarray:
        """(dof,) [rad] joint angles of motor positions ``ticks``."""
        return self.direction * (np.asarray(ticks, float) * (2 * math.pi) / p.TICKS_PER_REV - self.offset)

    def tick_range(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) ticks of the joint range [lower, upper] [rad], ordered for negative directions too."""
        a, b = self.ticks(lower), self.ticks(upper)
        return np.minimum(a, b), np.maximum(a, b)


class DynamixelRobot(Robot):
    """A hand of Dynamixel X motors; see the module docstring."""

    scheme: ClassVar[str] = "dynamixel"
    emulator: ClassVar[str | None] = "t2r_toolkit.robot.emulator:DynamixelBusEmulator"
    OPTIONS: ClassVar[dict[str, type]] = {"baud": int}

    def __init__(self, target: str, spec: HandSpec, **options: Any):
        super().__init__(target, spec, **options)
        unknown = sorted(set(options) - set(self.OPTIONS))
        if unknown:
            raise RobotError(f"{self.uri}: unknown option(s) {', '.join(unknown)}; valid: {', '.join(self.OPTIONS)}")
        self.config = robot_config(spec)
        try:
            self.baud = int(options.get("baud", self.config.baud))
        except (TypeError, ValueError):
            raise RobotError(f"{self.uri}: option baud={options['baud']!r} is not an integer") from None
        self.map = TickMap.from_config(self.config)
        self.ids = list(self.config.ids)
        self.joint_of = dict(zip(self.ids, spec.joints))
        self.cycles = 0
        self._sdk = sdk()
        self._port: Any = None
        self._ph = self._sdk.PacketHandler(2.0)
        self._reader: Any = None
        self._writer: Any = None

    # -- connection ---------------------------------------------------------------------------------
    def open(self) -> None:
        if self._port is not None:
            return
        port = self._sdk.PortHandler(self.target)
        try:
            port.baudrate = self.baud
            if not port.openPort():
                raise RobotError(f"{self.uri}: baud rate {self.baud} is not one the port supports")
        except (OSError, ValueError) as exc:
            raise RobotError(f"{self.uri}: cannot open serial port {self.target!r}: {_why(exc)}") from None
        except Exception as exc:  # serial.SerialException
            if type(exc).__name__ != "SerialException":
                raise
            raise RobotError(f"{self.uri}: cannot open serial port {self.target!r}: {_why(exc)}") from None
        self._port = port
        missing = [i for i in self.ids if self._ping(i) is None]
        if missing:
            self.close()
            answered = len(self.ids) - len(missing)
            raise RobotError(f"{self.uri}: motor(s) {', '.join(map(str, missing))} did not answer a ping at "
                             f"{self.baud} baud ({answered} of {len(self.ids)} answered; ids from "
                             f"{self.spec.file.name} robot.ids)")
        self._reader = self._sdk.GroupSyncRead(port, self._ph, *p.STATE_BLOCK)
        self._writer = self._sdk.GroupSyncWrite(port, self._ph, p.GOAL_POSITION.address, p.GOAL_POSITION.size)
        for i in self.ids:
            self._reader.addParam(i)
            self._writer.addParam(i, [0, 0, 0, 0])

    def close(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.closePort()
            except Exception as exc:  # noqa: BLE001 - a vanished adapter may fail to close; nothing is lost
                log.debug("%s: close: %s", self.uri, exc)

    def _ping(self, motor_id: int) -> int | None:
        model, result, _ = self._ph.ping(self._port, motor_id)
        return model if result == self._sdk.COMM_SUCCESS else None

    # -- configuration ------------------------------------------------------------------------------
    def enable(self) -> None:
        """Torque off, operating mode and current limit (EEPROM), goal = present position, goal current, gains,
        torque on; then every motor must report torque on."""
        cfg = self.config
        n = len(self.ids)
        current = round(cfg.current_limit_ma / p.CURRENT_UNIT_MA)
        self.sync_write(p.TORQUE_ENABLE, [0] * n)
        self.sync_write(p.OPERATING_MODE, [cfg.mode_value] * n)
        self.sync_write(p.CURRENT_LIMIT, [current] * n)
        modes = self.sync_read(p.OPERATING_MODE)
        wrong = [i for i, m in zip(self.ids, modes) if m != cfg.mode_value]
        if wrong:
            raise RobotError(f"{self.uri}: motor(s) {', '.join(map(str, wrong))} refused operating mode "
                             f"{cfg.mode_value} ({cfg.operating_mode})")
        self.write(self.read().position)  # torque comes on where the hand is
        self.sync_write(p.GOAL_CURRENT, [current] * n)
        gains = [cfg.gains.of(joint) for joint in self.spec.joints]
        self.sync_write(p.POSITION_P_GAIN, [g[0] for g in gains])
        self.sync_write(p.POSITION_I_GAIN, [g[1] for g in gains])
        self.sync_write(p.POSITION_D_GAIN, [g[2] for g in gains])
        self.sync_write(p.TORQUE_ENABLE, [1] * n)
        off = [i for i, on in zip(self.ids, self.sync_read(p.TORQUE_ENABLE)) if on != 1]
        if off:
            raise RobotError(f"{self.uri}: motor(s) {', '.join(map(str, off))} did not enable torque")

    def disable(self) -> int:
        """Torque off by one broadcast write (reaches every motor that hears the bus), confirmed motor by motor."""
        if self._port is None:
            return 0
        try:
            self._port.is_using = False
            self._ph.write1ByteTxOnly(self._port, p.BROADCAST_ID, p.TORQUE_ENABLE.address, 0)
            time.sleep(0.002)
            # one read per motor, not a sync read: a silent motor must not hide the others' answers
            return sum(1 for motor_id in self.ids if self._read_one(motor_id, p.TORQUE_ENABLE) == 0)
        except Exception as exc:  # noqa: BLE001 - a safe stop must not raise; the caller reports the count
            log.warning("%s: torque off: %s", self.uri, exc)
            return 0

    # -- the cycle ----------------------------------------------------------------------------------
    def write(self, q: np.ndarray) -> None:
        ticks = self.map.ticks(q)
        for motor_id, value in zip(self.ids, ticks):
            self._writer.changeParam(motor_id, list(p.pack_value(p.GOAL_POSITION, int(value))))
        self._tx(self._writer.txPacket, "sync write of goal positions")

    def read(self) -> JointsFrame:
        data = self._read_block(*p.STATE_BLOCK, reader=self._reader)
        t_host = time.time()
        current = np.array([p.unpack_value(p.PRESENT_CURRENT, d) for d in data], float)
        velocity = np.array([p.unpack_value(p.PRESENT_VELOCITY, d, 2) for d in data], float)
        ticks = np.array([p.unpack_value(p.PRESENT_POSITION, d, 6) for d in data], float)
        rad_s = velocity * p.VELOCITY_UNIT_RPM * 2 * math.pi / 60.0
        self.cycles += 1
        return JointsFrame(t_device=math.nan, t_host=t_host, position=self.map.angles(ticks),
                           velocity=self.map.direction * rad_s,
                           effort=self.map.direction * current * p.CURRENT_UNIT_MA / 1000.0)

    # -- building blocks --------------------------------------------------------------------------------
    def sync_write(self, field: p.Field, values: list[int]) -> None:
        """One group sync write of ``field`` = ``values`` (one per motor, in joint order)."""
        group = self._sdk.GroupSyncWrite(self._port, self._ph, field.address, field.size)
        for motor_id, value in zip(self.ids, values):
            group.addParam(motor_id, list(p.pack_value(field, int(value))))
        self._tx(group.txPacket, f"sync write of address {field.address}")

    def sync_read(self, field: p.Field) -> list[int]:
        """``field`` of every motor, in joint order, by one group sync read."""
        group = self._sdk.GroupSyncRead(self._port, self._ph, field.address, field.size)
        for motor_id in self.ids:
            group.addParam(motor_id)
        return [p.unpack_value(field, d) for d in self._read_block(field.address, field.size, reader=group)]

    def _read_block(self, address: int, length: int, *, reader: Any) -> list[bytes]:
        """Send ``reader``'s sync read, then take each motor's status packet in turn (so a failure names it)."""
        sdk = self._sdk
        self._tx(reader.txPacket, f"sync read of address {address}")
        out: list[bytes] = []
        for motor_id in self.ids:
            try:
                data, result, error = self._ph.readRx(self._port, motor_id, length)
            except Exception as exc:  # noqa: BLE001 - pyserial raises SerialException/OSError when the port vanishes
                raise BusError(f"{self.uri}: serial port failed: {_why(exc)}", kind="port") from None
            if result != sdk.COMM_SUCCESS:
                kind = "corrupt" if result == sdk.COMM_RX_CORRUPT else "timeout"
                what = "sent a corrupt status packet (CRC mismatch)" if kind == "corrupt" else \
                    "did not answer (no status packet)"
                raise BusError(f"{self.uri}: motor {motor_id} (joint {self.joint_of[motor_id]!r}) {what}",
                               motor=motor_id, kind=kind)
            if error & p.ERR_ALERT:
                raise BusError(f"{self.uri}: motor {motor_id} (joint {self.joint_of[motor_id]!r}) reports a hardware "
                               "error (overload, overheating or voltage; see its Hardware Error Status, address 70)",
                               motor=motor_id, kind="hardware")
            out.append(bytes(data))
        return out

    def _tx(self, send: Any, what: str) -> None:
        try:
            result = send()
        except Exception as exc:  # noqa: BLE001 - SerialException/OSError when the adapter is unplugged
            raise BusError(f"{self.uri}: {what} failed: {_why(exc)}", kind="port") from None
        if result != self._sdk.COMM_SUCCESS:
            raise BusError(f"{self.uri}: {what} failed: {self._ph.getTxRxResult(result)}", kind="port")

    def describe(self) -> list[dict[str, Any]]:
        rows = []
        for motor_id, joint in zip(self.ids, self.spec.joints):
            model = self._ping(motor_id)
            row: dict[str, Any] = {"id": motor_id, "joint": joint, "model": model}
            if model is not None:
                for name, field in PROBE_FIELDS:
                    row[name] = self._read_one(motor_id, field)
                if row["voltage_v"] is not None:
                    row["voltage_v"] /= 10.0
                if row["position"] is not None:
                    k = self.ids.index(motor_id)
                    row["angle_rad"] = float(self.map.angles(np.array([row["position"]] * self.dof))[k])
            rows.append(row)
        return rows

    def _read_one(self, motor_id: int, field: p.Field) -> int | None:
        """One motor's ``field`` by a single read, or None when it does not answer."""
        self._port.is_using = False  # a cycle cut short by an error may have left the SDK's port marked busy
        data, result, _ = self._ph.readTxRx(self._port, motor_id, field.address, field.size)
        return p.unpack_value(field, data) if result == self._sdk.COMM_SUCCESS else None


def _why(exc: BaseException) -> str:
    import os

    errno = getattr(exc, "errno", None)
    return os.strerror(errno) if errno else (str(exc) or type(exc).__name__)

"""Dynamixel Protocol 2.0: packets, CRC-16 and the X-series control table the toolkit uses.

A packet is ``FF FF FD 00 | id | length (2, LE) | instruction | params | CRC-16 (2, LE)``, where ``length``
counts instruction + params + CRC. A status packet's instruction is 0x55 and its first param the error byte.
Inside the packet body ``FF FF FD`` is byte-stuffed to ``FF FF FD FD``; the CRC (polynomial 0x8005, initial
value 0, no reflection) covers the stuffed packet from the first header byte. The driver builds its packets
with ``dynamixel-sdk``; this module is what the bus emulator (`t2r_toolkit.robot.emulator`) speaks, written
from the protocol's definition so that the two are independent.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
STATUS = 0x55

# instructions
PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x08
SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE = 0x82, 0x83, 0x92, 0x93

# status error byte (low 7 bits: the error number; bit 7: a hardware alert, see HARDWARE_ERROR_STATUS)
ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC, ERR_DATA_RANGE, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = range(1, 8)
ERR_ALERT = 0x80


@dataclass(frozen=True)
class Field:
    """One control-table item: address, size [bytes], whether it is signed, whether it may be written."""

    address: int
    size: int
    signed: bool = False
    writable: bool = True


# X-series control table (XC330-M288 e-Manual): EEPROM below 64 (writable only with torque off), RAM above.
MODEL_NUMBER = Field(0, 2, writable=False)
FIRMWARE_VERSION = Field(6, 1, writable=False)
ID = Field(7, 1)
BAUD_RATE = Field(8, 1)
RETURN_DELAY_TIME = Field(9, 1)
OPERATING_MODE = Field(11, 1)
CURRENT_LIMIT = Field(38, 2)
MAX_POSITION_LIMIT = Field(48, 4)
MIN_POSITION_LIMIT = Field(52, 4)
TORQUE_ENABLE = Field(64, 1)
LED = Field(65, 1)
STATUS_RETURN_LEVEL = Field(68, 1)
HARDWARE_ERROR_STATUS = Field(70, 1, writable=False)
POSITION_D_GAIN = Field(80, 2)
POSITION_I_GAIN = Field(82, 2)
POSITION_P_GAIN = Field(84, 2)
GOAL_CURRENT = Field(102, 2, signed=True)
GOAL_POSITION = Field(116, 4, signed=True)
PRESENT_CURRENT = Field(126, 2, signed=True, writable=False)
PRESENT_VELOCITY = Field(128, 4, signed=True, writable=False)
PRESENT_POSITION = Field(132, 4, signed=True, writable=False)
PRESENT_INPUT_VOLTAGE = Field(144, 2, writable=False)
PRESENT_TEMPERATURE = Field(146, 1, writable=False)
EEPROM_END = 64
TABLE_SIZE = 147

STATE_BLOCK = (PRESENT_CURRENT.address, 10)
"""One sync read of 10 bytes from 126: present current (2), velocity (4), position (4)."""

XC330_M288 = 1240
"""The Model Number of the XC330-M288 (LEAP's motor)."""
TICKS_PER_REV = 4096
VELOCITY_UNIT_RPM = 0.229
"""Present Velocity unit [rev/min]."""
CURRENT_UNIT_MA = 1.0
"""Present/Goal Current unit of the XC330 [mA]."""
BAUD_RATES = {9600: 0, 57600: 1, 115200: 2, 1_000_000: 3, 2_000_000: 4, 3_000_000: 5, 4_000_000: 6, 4_500_000: 7}
"""Baud rate [bit/s] -> the Baud Rate register value."""


# -- CRC and framing ------------------------------------------------------------------------------------
def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """Protocol 2.0 CRC-16 (polynomial 0x8005, MSB first, initial ``crc``) of ``data``."""
    table = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert the stuffing byte after every ``FF FF FD`` in ``body`` (instruction + params)."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def encode(packet_id: int, instruction: int, params: bytes = b"") -> bytes:
    """One packet on the wire: header, id, length, stuffed instruction + params, CRC."""
    body = stuff(bytes([instruction]) + bytes(params))
    head = HEADER + struct.pack("<BH", packet_id, len(body) + 2)
    frame = head + body
    return frame + struct.pack("<H", crc16(frame))


def status(packet_id: int, error: int = 0, params: bytes = b"") -> bytes:
    """A status packet (instruction 0x55) with ``error`` and ``params``."""
    return encode(packet_id, STATUS, bytes([error]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """A decoded packet: id, instruction, params (unstuffed)."""

    id: int
    instruction: int
    params: bytes


class Decoder:
    """Splits a byte stream into packets; skips garbage and counts packets whose CRC does not match."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.crc_errors = 0
        self.garbage = 0

    def feed(self, data: bytes) -> list[Packet | int]:
        """The packets completed by ``data``; a packet with a bad CRC yields its id (an int) instead."""
        self._buf += data
        out: list[Packet | int] = []
        while True:
            start = self._buf.find(HEADER)
            if start < 0:
                keep = 3 if self._buf.endswith(b"\xff\xff\xfd") else 2 if self._buf.endswith(b"\xff\xff") else \
                    1 if self._buf.endswith(b"\xff") else 0
                self.garbage += len(self._buf) - keep
                del self._buf[:len(self._buf) - keep]
                return out
            if start:
                self.garbage += start
                del self._buf[:start]
            if len(self._buf) < 7:
                return out
            packet_id, length = struct.unpack_from("<BH", self._buf, 4)
            if length < 3:  # no room for instruction + CRC: not a packet start
                del self._buf[:1]
                self.garbage += 1
                continue
            end = 7 + length
            if len(self._buf) < end:
                return out
            frame = bytes(self._buf[:end])
            del self._buf[:end]
            (crc,) = struct.unpack_from("<H", frame, end - 2)
            if crc16(frame[:-2]) != crc:
                self.crc_errors += 1
                out.append(packet_id)
                continue
            body = unstuff(frame[7:-2])
            out.append(Packet(packet_id, body[0], body[1:]))


def pack_value(field: Field, value: int) -> bytes:
    """``value`` as ``field.size`` little-endian bytes (two's complement where signed)."""
    value = int(value)
    if field.signed:
        return value.to_bytes(field.size, "little", signed=True)
    return (value & ((1 << (8 * field.size)) - 1)).to_bytes(field.size, "little")


def unpack_value(field: Field, data: bytes | bytearray | list[int], offset: int = 0) -> int:
    raw = bytes(data[offset:offset + field.size])
    return int.from_bytes(raw, "little", signed=field.signed)

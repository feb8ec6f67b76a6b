"""Protocol 2.0 framing of the emulator, checked against dynamixel-sdk's own implementation."""

from __future__ import annotations

import numpy as np
import pytest

from t2r_toolkit.robot import protocol as p


def test_crc16_matches_the_sdk_table_implementation():
    from dynamixel_sdk import PacketHandler

    sdk = PacketHandler(2.0)
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 31, 200):
        data = bytes(rng.integers(0, 256, n, dtype=np.uint8))
        assert p.crc16(data) == sdk.updateCRC(0, list(data), len(data))


def test_known_ping_packet():
    # the e-Manual's example: ping of id 1 is FF FF FD 00 01 03 00 01 19 4E
    assert p.encode(1, p.PING) == bytes.fromhex("FFFFFD0001030001194E")


def test_encode_decode_round_trip_with_byte_stuffing():
    params = bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x10])  # a body that needs stuffing
    wire = p.encode(3, p.WRITE, params)
    assert b"\xff\xff\xfd\xfd" in wire[7:]
    decoder = p.Decoder()
    (packet,) = decoder.feed(wire)
    assert packet == p.Packet(3, p.WRITE, params)


def test_decoder_skips_garbage_splits_chunks_and_reports_bad_crc():
    decoder = p.Decoder()
    good, bad = p.encode(5, p.PING), bytearray(p.encode(6, p.PING))
    bad[-1] ^= 0xFF
    stream = b"\x00\x13\xff" + good + bytes(bad) + p.encode(7, p.READ, b"\x84\x00\x04\x00")
    out = []
    for k in range(0, len(stream), 3):  # arrives in 3-byte pieces
        out += decoder.feed(stream[k:k + 3])
    assert out == [p.Packet(5, p.PING, b""), 6, p.Packet(7, p.READ, b"\x84\x00\x04\x00")]
    assert decoder.crc_errors == 1 and decoder.garbage == 3


@pytest.mark.parametrize("field,value", [(p.GOAL_POSITION, -5), (p.GOAL_POSITION, 4095), (p.PRESENT_CURRENT, -350),
                                         (p.CURRENT_LIMIT, 1750)])
def test_values_round_trip(field, value):
    assert p.unpack_value(field, p.pack_value(field, value)) == value

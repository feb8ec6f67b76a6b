"""The bus emulator driven by dynamixel-sdk: the instructions the driver uses, the motor model, the faults."""

from __future__ import annotations

import time

import pytest
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from t2r_toolkit.robot import protocol as p
from t2r_toolkit.robot.emulator import DynamixelBusEmulator, parse_fault


@pytest.fixture
def sdk(bus):
    port = PortHandler(bus.address)
    port.baudrate = 4_000_000
    assert port.openPort()
    yield port, PacketHandler(2.0)
    port.closePort()


def _sync_read(port, ph, ids, field):
    group = GroupSyncRead(port, ph, field.address, field.size)
    for i in ids:
        group.addParam(i)
    result = group.txRxPacket()
    return result, [group.getData(i, field.address, field.size) for i in ids]


def _sync_write(port, ph, values, field):
    group = GroupSyncWrite(port, ph, field.address, field.size)
    for i, v in values.items():
        group.addParam(i, list(p.pack_value(field, v)))
    assert group.txPacket() == COMM_SUCCESS


def test_ping_read_write_and_the_eeprom_rule(sdk, bus):
    port, ph = sdk
    assert ph.ping(port, 7) == (p.XC330_M288, COMM_SUCCESS, 0)
    assert ph.ping(port, 16)[1] == COMM_RX_TIMEOUT  # no such motor
    assert ph.read1ByteTxRx(port, 7, p.OPERATING_MODE.address) == (3, COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 7, p.OPERATING_MODE.address, 5) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 7, p.TORQUE_ENABLE.address, 1) == (COMM_SUCCESS, 0)
    # EEPROM (operating mode) cannot change with torque on: access error, value kept
    assert ph.write1ByteTxRx(port, 7, p.OPERATING_MODE.address, 3) == (COMM_SUCCESS, p.ERR_ACCESS)
    assert bus.value(7, p.OPERATING_MODE) == 5
    # present values are read-only; goal current is capped by the current limit
    assert ph.write4ByteTxRx(port, 7, p.PRESENT_POSITION.address, 0)[1] == p.ERR_ACCESS
    assert ph.write2ByteTxRx(port, 7, p.GOAL_CURRENT.address, 1800)[1] == p.ERR_DATA_LIMIT
    assert [w.address for w in bus.writes] == [p.OPERATING_MODE.address, p.TORQUE_ENABLE.address]


def test_sync_write_and_sync_read_and_the_first_order_lag(sdk, bus):
    port, ph = sdk
    ids = list(range(16))
    _sync_write(port, ph, dict.fromkeys(ids, 1), p.TORQUE_ENABLE)
    _sync_write(port, ph, {i: 2048 + 100 * i for i in ids}, p.GOAL_POSITION)
    result, first = _sync_read(port, ph, ids, p.PRESENT_POSITION)
    assert result == COMM_SUCCESS
    time.sleep(0.3)  # six time constants: within 0.25 % of the goal
    result, later = _sync_read(port, ph, ids, p.PRESENT_POSITION)
    assert result == COMM_SUCCESS
    for i in ids[1:]:
        assert 2048 <= first[i] < 2048 + 100 * i  # on the way, not there yet
        assert abs(later[i] - (2048 + 100 * i)) <= 1 + 0.0025 * 100 * i
    assert len(bus.goals) == 16 and {g.value - 100 * g.id for g in bus.goals} == {2048}


def test_a_blocked_finger_draws_current_up_to_its_goal_current(sdk, bus):
    port, ph = sdk
    ids = list(range(16))
    _sync_write(port, ph, dict.fromkeys(ids, 5), p.OPERATING_MODE)
    _sync_write(port, ph, dict.fromkeys(ids, 350), p.GOAL_CURRENT)
    _sync_write(port, ph, dict.fromkeys(ids, 1), p.TORQUE_ENABLE)
    bus.block(5, 2100)
    _sync_write(port, ph, {5: 2400, 6: 2100}, p.GOAL_POSITION)
    time.sleep(0.4)
    _, position = _sync_read(port, ph, ids, p.PRESENT_POSITION)
    _, current = _sync_read(port, ph, ids, p.PRESENT_CURRENT)
    signed = [c - 65536 if c > 32767 else c for c in current]
    assert position[5] == 2100 and abs(position[6] - 2100) <= 1  # blocked at the obstacle / free and arrived
    assert signed[5] == 350  # the ceiling: 2 mA/tick x 300 ticks would be 600
    assert abs(signed[6]) <= 4 and signed[7] == 0


@pytest.mark.parametrize("kind,result", [("silent", COMM_RX_TIMEOUT), ("corrupt", COMM_RX_CORRUPT)])
def test_faults_reach_the_sdk(sdk, bus, kind, result):
    port, ph = sdk
    assert _sync_read(port, ph, list(range(16)), p.PRESENT_POSITION)[0] == COMM_SUCCESS
    bus.set_fault(kind, 4)
    group = GroupSyncRead(port, ph, *p.STATE_BLOCK)
    for i in range(16):
        group.addParam(i)
    assert group.txPacket() == COMM_SUCCESS
    answers = [ph.readRx(port, i, 10)[1] for i in range(5)]
    assert answers == [COMM_SUCCESS] * 4 + [result]
    assert ph.ping(port, 3)[1] == COMM_SUCCESS  # the others still answer
    bus.clear_faults()
    assert ph.ping(port, 4)[1] == COMM_SUCCESS


def test_a_fault_from_a_time_and_bad_fault_names():
    assert parse_fault("5") == (5, 0.0) and parse_fault("5@2.5") == (5, 2.5)
    with pytest.raises(ValueError, match="expected ID or ID@SECONDS"):
        parse_fault("five")
    emulator = DynamixelBusEmulator([1, 2], faults={"silent": {2: 0.2}})
    with emulator as path:
        port = PortHandler(path)
        port.baudrate = 4_000_000
        assert port.openPort()
        ph = PacketHandler(2.0)
        assert ph.ping(port, 2)[1] == COMM_SUCCESS
        time.sleep(0.25)
        assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT and ph.ping(port, 1)[1] == COMM_SUCCESS
        port.closePort()
    with pytest.raises(ValueError, match=r"no motor 9 on the bus; ids: \[1, 2\]"):
        emulator.set_fault("corrupt", 9)
    with pytest.raises(ValueError, match="unknown fault 'slow'"):
        emulator.set_fault("slow", 1)

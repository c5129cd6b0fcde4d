"""The servo emulator: raw protocol bytes on its pty, and protocol 2.0 through the SDK."""

from __future__ import annotations

import os
import select
import time
import tty

import numpy as np
import pytest

from core.io.dynamixel import emulator_protocol as proto
from core.io.dynamixel.bus import ServoBus
from core.io.dynamixel.emulator import ServoEmulator
from core.robot import load_profile

pytestmark = pytest.mark.timeout(60)


class RawLine:
    """The client end of the emulator's pty, opened without any SDK."""

    def __init__(self, path: str):
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def send(self, data: bytes) -> None:
        os.write(self.fd, data)

    def recv(self, n: int, timeout: float = 2.0) -> bytes:
        out = b""
        deadline = time.monotonic() + timeout
        while len(out) < n:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.fd], [], [], left)[0]:
                break
            out += os.read(self.fd, n - len(out))
        return out

    def silent_for(self, seconds: float) -> bool:
        return not select.select([self.fd], [], [], seconds)[0]

    def close(self) -> None:
        os.close(self.fd)


@pytest.fixture
def p1():
    with ServoEmulator(1, ids=[1, 2, 3], return_delay_us=0) as emu:
        line = RawLine(emu.device_path)
        yield emu, line
        line.close()


def test_framing_matches_published_examples():
    # ROBOTIS e-Manual / forum examples, protocol 1.0 and 2.0.
    assert proto.p1_packet(1, proto.PING) == bytes.fromhex("ff ff 01 02 01 fb")
    assert proto.p1_packet(0, 3, bytes([0x0E, 0xFF, 0x01])) == bytes.fromhex("ff ff 00 05 03 0e ff 01 e9")
    assert proto.p2_packet(1, 3, bytes([0x40, 0, 1])) == bytes.fromhex("ff ff fd 00 01 06 00 03 40 00 01 db 66")
    assert proto.p2_packet(2, 3, bytes([0x40, 0, 1])).endswith(bytes.fromhex("eb 65"))
    assert proto.p2_packet(0xFE, 3, bytes([0x40, 0, 1])).endswith(bytes.fromhex("2b 96"))


def test_byte_stuffing_round_trip():
    region = bytes([0x03, 0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFD])
    stuffed = proto.stuff(region)
    assert stuffed == bytes([0x03, 0xFF, 0xFF, 0xFD, 0xFD, 0x01, 0xFF, 0xFF, 0xFD, 0xFD])
    assert proto.unstuff(stuffed) == region
    parser = proto.PacketParser(2)
    pkts = parser.feed(proto.p2_packet(5, proto.WRITE, region[1:]), 1.0)
    assert len(pkts) == 1 and pkts[0].valid and pkts[0].params == region[1:]


def test_ping_read_and_checksum_rules(p1):
    emu, line = p1
    line.send(bytes.fromhex("ff ff 01 02 01 fb"))
    assert line.recv(6) == bytes.fromhex("ff ff 01 02 00 fc")
    # READ model number (address 0, 2 bytes): 12 = AX-12A
    line.send(proto.p1_packet(2, proto.READ, bytes([0, 2])))
    assert line.recv(8) == proto.p1_packet(2, 0, bytes([12, 0]))
    # A bad checksum is answered with the checksum error bit (0x10), nothing executed.
    bad = bytearray(proto.p1_packet(3, proto.WRITE, bytes([24, 1])))
    bad[-1] ^= 0xFF
    line.send(bytes(bad))
    assert line.recv(6) == proto.p1_packet(3, 0x10)
    assert emu.register(3, "torque_enable") == 0
    assert emu.packets()[-1].valid is False
    # An unknown instruction: instruction error bit (0x40).
    line.send(proto.p1_packet(1, 0x77))
    assert line.recv(6) == proto.p1_packet(1, 0x40)


def test_broadcast_gets_no_status_packet(p1):
    emu, line = p1
    line.send(proto.p1_packet(0xFE, proto.WRITE, bytes([24, 1])))
    assert line.silent_for(0.2)
    assert all(emu.torque_states().values())


def test_reg_write_waits_for_action(p1):
    emu, line = p1
    line.send(proto.p1_packet(2, proto.REG_WRITE, bytes([25, 1])))      # LED on, deferred
    assert line.recv(6) == proto.p1_packet(2, 0)
    assert emu.register(2, "led") == 0 and emu.register(2, "registered") == 1
    line.send(proto.p1_packet(0xFE, proto.ACTION))
    assert line.silent_for(0.1)
    assert emu.register(2, "led") == 1 and emu.register(2, "registered") == 0


def test_range_angle_and_status_return_level(p1):
    emu, line = p1
    line.send(proto.p1_packet(1, proto.WRITE, bytes([30, 0x00, 0x04])))   # goal 1024 > 1023
    assert line.recv(6) == proto.p1_packet(1, 0x08)
    emu.set_register(1, "ccw_angle_limit", 800)
    line.send(proto.p1_packet(1, proto.WRITE, bytes([30, 0x84, 0x03])))   # goal 900 > CCW limit
    assert line.recv(6) == proto.p1_packet(1, 0x02)
    emu.set_register(1, "status_return_level", 1)                         # answer READ only
    line.send(proto.p1_packet(1, proto.WRITE, bytes([25, 1])))
    assert line.silent_for(0.1)
    line.send(proto.p1_packet(1, proto.READ, bytes([25, 1])))
    assert line.recv(7) == proto.p1_packet(1, 0, bytes([1]))


def test_return_delay_time_is_honoured():
    with pytest.raises(ValueError, match="outside"):
        ServoEmulator(1, ids=[1], return_delay_us=600)
    with ServoEmulator(1, ids=[1], return_delay_us=508) as emu:      # the register's maximum
        assert emu.register(1, "return_delay_time") == 254
        line = RawLine(emu.device_path)
        t0 = time.monotonic()
        line.send(proto.p1_packet(1, proto.PING))
        assert line.recv(6) == proto.p1_packet(1, 0)
        assert time.monotonic() - t0 >= 0.0005     # never sooner than the return delay
        line.close()


def test_silent_and_garbage_and_stalled_partial(p1):
    emu, line = p1
    emu.make_silent(2)
    line.send(proto.p1_packet(2, proto.PING))
    assert line.silent_for(0.1)
    # Line noise and a truncated packet before a good one: the good one is still answered.
    line.send(b"\x00\x13\xff" + proto.p1_packet(1, proto.PING)[:4])
    time.sleep(0.1)
    line.send(proto.p1_packet(3, proto.PING))
    assert line.recv(6) == proto.p1_packet(3, 0)


def test_traffic_log_is_bounded_and_timestamped():
    with ServoEmulator(1, ids=[1], log_size=5, return_delay_us=0) as emu:
        line = RawLine(emu.device_path)
        t0 = time.monotonic()
        for _ in range(8):
            line.send(proto.p1_packet(1, proto.PING))
            line.recv(6)
        assert len(emu.received) == 5
        assert all(t0 < p.time <= time.monotonic() for p in emu.received)
        line.close()


def test_protocol2_sync_read_and_alarms_through_sdk():
    arm = load_profile("xm430_arm")
    with ServoEmulator(2, ids=arm.servo_ids, return_delay_us=0) as emu:
        bus = ServoBus(emu.device_path, arm, latency_ms=25.0)
        bus.open()
        assert bus.scan() == {i: 1020 for i in arm.servo_ids}
        bus.set_torque(True)
        targets = arm.rest_deg + 20.0
        bus.write_goal_positions(arm.degrees_to_positions(targets))
        emu.set_alarm(3, "overload")
        time.sleep(0.3)                        # 20 degrees at 276 dps: 72 ms
        since = time.monotonic()
        statuses = bus.sync_read_status()
        sync_reads = emu.packets(since=since, instruction=proto.SYNC_READ)
        assert len(sync_reads) == 1                          # one instruction for all servos
        assert sync_reads[0].params == bytes([126, 0, 21, 0]) + bytes(arm.servo_ids)
        assert all(s.answered for s in statuses.values())
        for sid in (1, 2, 4, 5, 6):
            assert statuses[sid].position_deg == pytest.approx(20.0, abs=0.2)
            assert statuses[sid].alarms == ()
        assert "overload" in statuses[3].alarms and statuses[3].hardware_error & 0x20
        # the overloaded servo shut its torque off (Shutdown = 52 includes overload)
        assert bus.read_register(3, "torque_enable") == 0
        # a silent servo drops out of the Sync Read without losing the others
        emu.make_silent(5)
        statuses = bus.sync_read_status()
        assert not statuses[5].answered and np.isnan(statuses[5].position_deg)
        assert statuses[6].answered
        # torque off broadcast, protocol 2.0 bytes with the CRC of the spec
        since = time.monotonic()
        bus.torque_off_all(verify=False)
        off = emu.wait_for_packet(lambda p: p.servo_id == 0xFE and p.instruction == proto.WRITE,
                                  since=since)
        body = bytes.fromhex("ff ff fd 00 fe 06 00 03 40 00 00")
        crc = proto.crc16(body)
        assert off.raw == body + bytes([crc & 0xFF, crc >> 8])
        bus.close()


def test_protocol2_bad_crc_answers_crc_error():
    with ServoEmulator(2, ids=[1], return_delay_us=0) as emu:
        line = RawLine(emu.device_path)
        bad = bytearray(proto.p2_packet(1, proto.WRITE, bytes([64, 0, 1])))
        bad[-2] ^= 0x01
        line.send(bytes(bad))
        assert line.recv(11) == proto.p2_status(1, 0x03)
        assert emu.register(1, "torque_enable") == 0
        # EEPROM is locked while torque is on: access error (7)
        line.send(proto.p2_packet(1, proto.WRITE, bytes([64, 0, 1])))
        assert line.recv(11) == proto.p2_status(1, 0)
        line.send(proto.p2_packet(1, proto.WRITE, bytes([9, 0, 0])))     # return delay time
        assert line.recv(11) == proto.p2_status(1, 0x07)
        line.close()


def test_goal_write_can_switch_torque_on(p1):
    emu, line = p1
    line.send(proto.p1_packet(0xFE, proto.SYNC_WRITE, bytes([30, 2, 1, 0, 2, 2, 0, 2])))
    assert line.silent_for(0.1)
    assert not any(emu.torque_states().values())     # default: goals alone do not energise
    emu.set_goal_enables_torque()
    line.send(proto.p1_packet(0xFE, proto.SYNC_WRITE, bytes([30, 2, 1, 0, 2, 2, 0, 2])))
    assert line.silent_for(0.1)
    assert emu.torque_states() == {1: True, 2: True, 3: False}

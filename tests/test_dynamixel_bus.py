"""ServoBus with the real dynamixel_sdk against the servo emulator over a pty."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from core.errors import ServoBusError
from core.io.dynamixel.bus import ServoBus
from core.robot import load_profile

pytestmark = pytest.mark.timeout(60)

# Generous timeouts: the dev machine is shared, and with both cores busy the
# kernel's pty worker (not only the emulator thread) can be scheduled tens of ms
# late; these tests are about bytes and behaviour, not timing.
LATENCY_MS = 250.0


@pytest.fixture
def bus(emu, bioloid):
    b = ServoBus(emu.device_path, bioloid, latency_ms=LATENCY_MS)
    b.open()
    yield b
    b.close()


def test_sync_write_bytes_of_one_tick_are_exact(emu, bus, bioloid):
    # Rest pose: position = 512 + direction * zero_offset * 1023 / 300, rounded:
    # ids 3 and 6 (direction -1, offset -45) -> 665 = 0x299; ids 4, 5 -> 359 = 0x167.
    bus.write_goal_positions(bioloid.degrees_to_positions(bioloid.rest_deg))
    expected = bytes.fromhex(
        "ff ff fe 3a 83 1e 02"
        " 01 00 02  02 00 02  03 99 02  04 67 01  05 67 01  06 99 02"
        " 07 00 02  08 00 02  09 00 02  0a 00 02  0b 00 02  0c 00 02"
        " 0d 00 02  0e 00 02  0f 00 02  10 00 02  11 00 02  12 00 02"
        " 57")   # ~(0x4a8) & 0xff, sum by hand = 1192
    pkt = emu.wait_for_packet(lambda p: p.instruction == 0x83, timeout=2.0)
    assert pkt is not None and pkt.raw == expected
    # Shoulders pitched 90 degrees: 512 +- 306.9 -> 819 (0x333) and 205 (0xcd).
    targets = bioloid.rest_deg.copy()
    targets[0] = targets[1] = 90.0
    since = pkt.time
    bus.write_goal_positions(bioloid.degrees_to_positions(targets))
    pkt2 = emu.wait_for_packet(lambda p: p.instruction == 0x83, timeout=2.0, since=since)
    assert pkt2.raw[:13] == bytes.fromhex("ff ff fe 3a 83 1e 02 01 33 03 02 cd 00")
    assert pkt2.raw[13:-1] == expected[13:-1]
    assert pkt2.raw[-1] == 0x58          # sum grows by 0x33 + 1 + 0xcd - 2 = 255
    # One packet per tick, nothing else on the wire for it.
    assert len(emu.packets(since=since)) == 1


def test_torque_packets(emu, bus):
    bus.set_torque(True)
    on = emu.wait_for_packet(lambda p: p.instruction == 0x83, timeout=2.0)
    assert on.raw == bytes.fromhex("ff ff fe 28 83 18 01" + "".join(f"{i:02x}01" for i in range(1, 19)) + "80")
    assert all(emu.torque_states().values())       # handled before wait_for_packet returned
    report = bus.torque_off_all(verify=True)
    off = emu.wait_for_packet(lambda p: p.servo_id == 0xFE and p.instruction == 0x03, timeout=2.0)
    assert off.raw == bytes.fromhex("ff ff fe 04 03 18 00 e2")
    assert report == {i: "off" for i in range(1, 19)}
    assert not any(emu.torque_states().values())


def test_status_read_and_motion(emu, bus, bioloid):
    bus.set_torque(True)
    targets = bioloid.rest_deg.copy()
    targets[0] = 40.0
    bus.write_goal_positions(bioloid.degrees_to_positions(targets))
    st = bus.read_status(1)
    assert st.answered and st.torque_on is True and st.alarms == ()
    assert 11.0 < st.voltage_v <= 12.0 and 25 <= st.temperature_c <= 40
    # on its way toward the goal: at speed, with load (unless caught before it started)
    if 512 < st.position < bioloid.degrees_to_positions(targets)[0]:
        assert st.speed_dps > 0 and st.load > 0
    time.sleep(0.3)                                       # 40 degrees at 684 dps: 60 ms
    st = bus.read_status(1)
    assert st.position_deg == pytest.approx(40.0, abs=0.5)
    assert st.speed_dps == 0
    # every profile servo reads back, NaN-free
    statuses = bus.read_all_status()
    assert set(statuses) == set(range(1, 19))
    assert np.all(np.isfinite(bus.measured_deg()))


def test_overheat_alarm_reaches_status(emu, bus):
    bus.set_torque(True)
    emu.set_alarm(7, "overheat")
    st = bus.read_status(7)
    assert "overheat" in st.alarms
    assert st.error_byte & 0x04
    assert st.temperature_c > 70
    # The AX-12A's shutdown setting (overheat, overload) drops its torque by itself.
    assert st.torque_on is False
    assert bus.read_status(8).alarms == ()


def test_silent_servo_reads_nan_and_is_flagged(emu, bus):
    emu.make_silent(4)
    for k in range(100):
        st = bus.read_status(4)
        assert not st.answered and st.position is None and math.isnan(st.temperature_c)
        assert "no status packet" in st.last_comm
        if st.silent:
            break
    # flagged after silent_after misses spanning silent_after_s, not at the first miss
    assert st.silent and bus.silent_after <= st.misses < 100
    assert st.read_time - st.first_miss_time >= bus.silent_after_s
    emu.make_silent(4, False)
    st = bus.read_status(4)
    assert st.answered and "silent" not in st.alarms


def test_corrupt_reply_is_a_miss(emu, bus):
    emu.corrupt_checksum(2)
    st = bus.read_status(2)
    assert not st.answered and "Incorrect status packet" in st.last_comm


def _steal_replies(monkeypatch, bus, times: int) -> list[int]:
    """The next ``times`` reads of the port find their bytes taken by another reader, as when
    ``core estop`` verifies its stop beside a running ``play`` (pyserial's own exception)."""
    import serial

    ser = bus._port.ser
    real = ser.read
    left = [times]

    def read(size=1):
        if left[0] > 0:
            left[0] -= 1
            real(size)           # the other reader got them
            raise serial.SerialException("device reports readiness to read but returned no data "
                                         "(device disconnected or multiple access on port?)")
        return real(size)

    monkeypatch.setattr(ser, "read", read)
    return left


def test_a_reply_another_reader_took_is_a_miss_not_a_lost_port(emu, bus, monkeypatch):
    from core.io.dynamixel.bus import MAX_TAKEN_REPLIES

    _steal_replies(monkeypatch, bus, 2)
    for _ in range(2):
        st = bus.read_status(3)
        assert not st.answered and not bus.port_lost
    assert bus.read_status(3).answered and bus.taken_replies == 0       # then it answers again
    # A port that keeps saying so is hung up: lost after MAX_TAKEN_REPLIES in a row.
    _steal_replies(monkeypatch, bus, 10 * MAX_TAKEN_REPLIES)
    with pytest.raises(ServoBusError, match="lost"):
        for _ in range(MAX_TAKEN_REPLIES + 2):
            bus.read_status(3)
    assert bus.port_lost


def test_poll_respects_budget_and_round_robin(emu, bus):
    assert bus.poll_status_step(0.0001) == []           # nothing fits: nothing is read
    seen = [bus.poll_status_step(1.0)[0].servo_id for _ in range(18)]
    assert sorted(seen) == list(range(1, 19))


def test_closed_port_raises_servo_bus_error(emu, bus, bioloid):
    pos = bioloid.degrees_to_positions(bioloid.rest_deg)
    bus.write_goal_positions(pos)
    emu.close_port()
    with pytest.raises(ServoBusError, match="lost"):
        bus.write_goal_positions(pos)
        bus.read_status(1)
    assert bus.port_lost


def test_open_missing_port_raises():
    with pytest.raises(ServoBusError, match="cannot open servo port"):
        ServoBus("/dev/does-not-exist", load_profile("bioloid")).open()


def test_reconnect_after_bus_fault(emu, bus):
    for sid in range(1, 19):
        emu.make_silent(sid)
    assert bus.ping(1) is None
    for sid in range(1, 19):
        emu.make_silent(sid, False)
    assert bus.reconnect() == list(range(1, 19))


def test_one_thread_owns_the_port(emu, bus):
    bus.ping(1)
    errors = []

    def other():
        try:
            bus.ping(1)
        except RuntimeError as exc:
            errors.append(str(exc))

    t = threading.Thread(target=other, name="intruder")
    t.start()
    t.join()
    assert errors and "owned by thread" in errors[0]
    bus.release()
    t = threading.Thread(target=lambda: bus.ping(1))
    t.start()
    t.join()
    bus.ping(1)       # that thread ended: ownership passes back


def test_goal_values_are_range_checked(bus):
    with pytest.raises(ValueError, match="outside 0..1023"):
        bus.write_goal_positions(np.full(18, 1024))
    with pytest.raises(ValueError, match="shape"):
        bus.write_goal_positions(np.zeros(5, dtype=int))


def test_serial_ports_are_listed():
    from core.io.dynamixel.ports import SerialPortInfo, list_serial_ports

    ports = list_serial_ports()
    assert all(isinstance(p, SerialPortInfo) and p.device.startswith("/dev/") for p in ports)
    assert [p.device for p in ports] == sorted(p.device for p in ports)

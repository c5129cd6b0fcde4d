"""DynamixelSink: the playback engine's Sink on the emulated Bioloid."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from core.errors import ServoBusError
from core.io.dynamixel.emulator import ServoEmulator
from core.io.dynamixel.sink import DynamixelSink
from core.playback.sink import Sink
from core.robot import load_profile

pytestmark = pytest.mark.timeout(60)
#: Patient pings and first reads at open: with both cores busy the emulator's replies can be late.
PATIENT = dict(open_waits_ms=(250.0, 1000.0, 3000.0))


@pytest.fixture
def sink(emu, bioloid):
    s = DynamixelSink(emu.device_path, bioloid, latency_ms=25.0, tick_budget_s=0.1, **PATIENT)
    s.open()
    yield s
    s.close()


def test_is_a_sink_and_plays(emu, sink, bioloid):
    assert isinstance(sink, Sink)
    targets = bioloid.rest_deg.copy()
    targets[4] = 60.0                                   # r_elbow
    for k in range(40):
        sink.write(targets, k * 0.01)
    # The servos arrive (360 dps hardware limit); keep writing until every one has been read there.
    deadline, k = time.monotonic() + 20.0, 40
    while time.monotonic() < deadline and not np.nanmax(np.abs(sink.status().measured_deg - targets)) < 1.0:
        sink.write(targets, k * 0.01)
        k += 1
        time.sleep(0.005)
    assert all(emu.torque_states().values())
    # torque went on only after the first goals were on the bus
    writes = [p for p in emu.packets() if p.instruction == 0x83]
    assert writes[0].params[0] == 32                    # moving speeds (hardware limit), at open
    assert writes[1].params[0] == 30 and writes[2].params[0] == 24   # goals, then torque on
    st = sink.status()
    assert st.connected and st.torque_on and not st.alarms
    assert st.measured_deg.shape == (18,)
    assert np.nanmax(np.abs(st.measured_deg - targets)) < 1.0
    assert st.detail["servos"]["5"]["answered"] is True
    # hardware speed limit: 360 dps / (0.111 rpm * 6) -> 541 units on servo 1
    assert emu.register(1, "moving_speed") == 541
    # NaN holds the joint's last target
    held = targets.copy()
    held[4] = np.nan
    sink.write(held, 1.0)
    assert emu.register(5, "goal_position") == bioloid.degrees_to_positions(targets)[4]


def test_overheat_alarm_is_reported_fatal(emu, sink, bioloid):
    sink.write(bioloid.rest_deg, 0.0)
    emu.set_alarm(9, "overheat")        # the servo's own shutdown switches its torque off
    with pytest.raises(ServoBusError, match=r"servo 9 .*torque OFF.*alarm shutdown \(overheat\)") as err:
        for k in range(200):
            sink.write(bioloid.rest_deg, k * 0.01)
    assert err.value.kind == "torque_lost"
    alarms = [a for a in sink.status().alarms if a.kind == "overheat"]
    assert alarms and alarms[0].source == "servo 9" and alarms[0].fatal
    assert "overheating" in alarms[0].message


def test_silent_servo_raises_and_never_hangs(emu, bioloid):
    s = DynamixelSink(emu.device_path, bioloid, latency_ms=25.0, tick_budget_s=0.1, **PATIENT)
    s.open()
    emu.make_silent(12)
    with pytest.raises(ServoBusError, match="servo 12 .*stopped answering"):
        for k in range(18 + 100):
            s.write(bioloid.rest_deg, k * 0.01)
    st = s.status()
    assert any(a.kind == "silent" and a.fatal for a in st.alarms)
    assert st.detail["servos"]["12"]["position"] is None
    s.close()


def test_port_closed_mid_stream_raises(emu, sink, bioloid):
    errors: list[Exception] = []

    def engine():
        try:
            for k in range(1000):
                sink.write(bioloid.rest_deg, k * 0.01)
                time.sleep(0.002)
        except ServoBusError as exc:
            errors.append(exc)

    t = threading.Thread(target=engine)
    t.start()
    time.sleep(0.2)
    emu.close_port()
    t.join(timeout=10)
    assert not t.is_alive()
    assert errors and "lost" in str(errors[0])
    st = sink.status()
    assert not st.connected and st.alarms[0].kind == "port_lost" and st.alarms[0].fatal
    sink.close()
    sink.close()                                   # twice is fine


def test_torque_off_and_re_enable(emu, sink, bioloid):
    sink.write(bioloid.rest_deg, 0.0)
    assert all(emu.torque_states().values())
    since = time.monotonic()
    sink.torque_off()
    # a broadcast gets no reply: wait until the emulator has taken it off the wire
    assert emu.wait_for_packet(lambda p: p.servo_id == 0xFE and p.instruction == 0x03, since=since)
    assert not any(emu.torque_states().values())
    sink.write(bioloid.rest_deg, 0.1)              # an e-stop latch is not undone by a write
    assert not any(emu.torque_states().values())
    sink.re_enable_torque()
    sink.write(bioloid.rest_deg, 0.2)
    assert all(emu.torque_states().values())


def test_open_fails_when_a_servo_is_missing(bioloid):
    with ServoEmulator(1, ids=range(1, 18), return_delay_us=0) as emu:
        s = DynamixelSink(emu.device_path, bioloid, latency_ms=25.0, **PATIENT)
        with pytest.raises(ServoBusError, match=r"servo\(s\) 18 .* do not answer"):
            s.open()


def test_protocol2_sink_reads_status_by_sync_read():
    arm = load_profile("xm430_arm")
    with ServoEmulator(2, ids=arm.servo_ids, return_delay_us=0) as emu:
        s = DynamixelSink(emu.device_path, arm, latency_ms=25.0, tick_budget_s=0.2, **PATIENT)
        s.open()
        targets = arm.rest_deg + 10.0
        for k in range(10):
            s.write(targets, k * 0.01)
        time.sleep(0.2)                                  # 10 degrees at 180 dps
        s.write(targets, 0.3)
        st = s.status()
        assert np.allclose(st.measured_deg, targets, atol=0.2)
        assert emu.packets(instruction=0x82)             # Sync Read, not servo-by-servo READs
        # per tick only the torque check reads one register of one servo (Torque Enable, 64);
        # the status blocks are READ one by one only at open (from where the robot is)
        since_open = emu.packets(instruction=0x83)[1].time        # [0]: moving speeds, [1]: first goals
        assert {p.params for p in emu.packets(since=since_open, instruction=0x02)} == {bytes([64, 0, 1, 0])}
        emu.set_alarm(2, "overheat")
        s.write(targets, 0.4)
        kinds = {(a.source, a.kind) for a in s.status().alarms}
        assert ("servo 2", "overheat") in kinds
        s.close()


def test_open_reads_every_servo_so_the_engine_starts_from_the_real_pose(emu, bioloid):
    for sid in bioloid.servo_ids:
        emu.move_by_hand(sid, 600)                    # the robot is not at rest
    s = DynamixelSink(emu.device_path, bioloid, latency_ms=25.0, **PATIENT)
    s.open()
    try:
        st = s.status()
        assert sorted(map(int, st.detail["servos"])) == list(bioloid.servo_ids)
        assert all(v["answered"] for v in st.detail["servos"].values())
        expected = bioloid.positions_to_degrees(np.full(len(bioloid.joints), 600))
        assert np.allclose(st.measured_deg, expected, atol=0.2)
        assert not any(emu.torque_states().values())            # torque stays off until the first goal
    finally:
        s.close()


def test_a_missed_status_read_keeps_the_last_reading_and_says_why(emu, bioloid):
    s = DynamixelSink(emu.device_path, bioloid, latency_ms=10.0, tick_budget_s=0.05, silent_after=1000,
                      **PATIENT)
    s.open()
    try:
        s.write(bioloid.rest_deg, 0.0)                             # goals, then torque on
        before = s.status().detail["servos"]["4"]
        emu.make_silent(4)
        k = 1
        while s.status().detail["servos"]["4"]["misses"] == 0:     # until servo 4's turn has come
            s.write(bioloid.rest_deg, k * 0.01)
            k += 1
            assert k < 500
        st = s.status()
        row = st.detail["servos"]["4"]
        # Not a red row with "-": the last reading stays on show, the miss is counted with its reason.
        assert row["answered"] is True and row["position"] == before["position"]
        assert row["misses"] >= 1 and "no status packet" in row["last_comm"].lower()
        notes = [a for a in st.alarms if a.kind == "missed_read"]
        assert notes and notes[0].source == "servo 4" and not notes[0].fatal
        assert "missed a status read" in notes[0].message and st.detail["missed_reads"] >= 1
        emu.make_silent(4, False)
        while s.status().detail["servos"]["4"]["misses"] > 0:
            s.write(bioloid.rest_deg, k * 0.01)
            k += 1
            assert k < 1000
        assert not [a for a in s.status().alarms if a.kind == "missed_read"]
    finally:
        s.close()


def test_a_bus_that_comes_up_late_is_waited_for_not_raced(bioloid):
    """The demo's own emulator may answer a second late on a loaded machine (issue 15, item 7)."""
    import threading

    from core.io.dynamixel.bus import ServoBus

    with ServoEmulator(1, ids=bioloid.servo_ids, return_delay_us=0) as emu:
        for sid in bioloid.servo_ids:
            emu.make_silent(sid)
        waker = threading.Timer(0.5, lambda: [emu.make_silent(sid, False) for sid in bioloid.servo_ids])
        waker.start()
        bus = ServoBus(emu.device_path, bioloid)
        bus.open()
        try:
            assert bus.wait_until_answering(30.0) == []
        finally:
            bus.close()
            waker.join()


def test_a_rearm_or_reconnect_sets_the_servos_speed_limits_again_before_torque_on(emu, sink, bioloid):
    # A servo that lost power comes back with its RAM defaults: moving speed 0, "no limit". Found by
    # an audit (24 Dec): after the re-arm the servo ran with no speed limit of its own.
    sink.write(bioloid.rest_deg, 0.0)
    limit = emu.register(5, "moving_speed")
    for recover in (sink.re_enable_torque, sink.reconnect):
        sink.torque_off()
        emu.set_register(5, "moving_speed", 0)           # the brown-out
        since = time.monotonic()
        recover()
        sink.write(bioloid.rest_deg, 1.0)
        assert emu.register(5, "moving_speed") == limit, recover.__name__
        writes = [p for p in emu.packets(since=since) if p.instruction == 0x83]
        order = [p.params[0] for p in writes]
        assert order.index(32) < order.index(24), (recover.__name__, order)    # speeds, then torque on
        assert emu.register(5, "torque_enable") == 1

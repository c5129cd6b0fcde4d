"""Mirror end to end: demo source -> tracker -> retarget -> engine -> MuJoCo preview / servo emulator."""

from __future__ import annotations

import functools
import json
import socket
import threading
import time

import numpy as np
import pytest

from core.demo import DemoPerformer
from core.playback.engine import PlaybackEngine
from core.sources import open_source
from core.sources.mirror import DISENGAGED, ENGAGED, ENGAGING, Mirror
from tests.waiting import wait_until


class RecordingSink:
    """Wraps a real sink and logs every write (monotonic time, targets)."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name
        self.writes: list[tuple[float, np.ndarray]] = []
        self._lock = threading.Lock()

    def open(self):
        self.inner.open()

    def write(self, targets, t):
        self.inner.write(targets, t)
        with self._lock:
            self.writes.append((time.monotonic(), np.array(targets)))

    def torque_off(self):
        self.inner.torque_off()

    def status(self):
        return self.inner.status()

    def close(self):
        self.inner.close()

    def log(self, since=-np.inf):
        with self._lock:
            return [(t, x) for t, x in self.writes if t >= since]


#: ``_wait(pred, timeout)``: :func:`tests.waiting.wait_until`, polling every 10 ms.
_wait = functools.partial(wait_until, interval_s=0.01)


def test_demo_on_mujoco_follows_and_engages_without_a_jump(bioloid):
    pytest.importorskip("mujoco")
    from core.io.mujoco_sink import MujocoSink

    sink = RecordingSink(MujocoSink(bioloid, width=64, height=48))
    engine = PlaybackEngine(bioloid, [sink], watchdog_s=0.3)
    # Drumming performer; no lost frames so the watchdog stays out of this test.
    source = open_source("demo://?seconds=6&seed=1&lost=0&glitches=0")
    engine.start()
    mirror = Mirror(source, bioloid, engine, engage_speed_dps=45.0)
    try:
        mirror.start(engage=False)
        assert mirror.clutch == DISENGAGED
        time.sleep(1.5)                      # the performer's arms are up by now; the robot is at rest
        assert np.abs(engine.state.commanded_deg - bioloid.rest_deg).max() < 1e-6
        t_engage = time.monotonic()
        mirror.engage()
        assert mirror.clutch in (ENGAGING, ENGAGED)
        assert _wait(lambda: mirror.clutch == ENGAGED, 6.0), mirror.status()
        t_engaged = time.monotonic()
        clamps_while_engaging = engine.state.counters["velocity_clamps"]
        time.sleep(1.5)
        follow = sink.log(since=t_engaged + 0.3)
    finally:
        mirror.stop()
        engine.shutdown()
        source.close()
    # Writes before the ramp caught up carry only the ramp (after it, the live pose passes through).
    assert t_engage < mirror.engaged_at <= t_engaged
    log = [(t, x) for t, x in sink.log(since=t_engage) if t < mirror.engaged_at]
    times = np.array([t for t, _ in log])
    ramp = np.array([x for _, x in log])
    dt = 1.0 / engine.rate_hz
    # The clutch ramp is limited in wall time: over any 0.1 s no joint moved faster than 45 deg/s
    # (30 % slack); without the clutch the first ticks would move at the 360 deg/s velocity clamp.
    # Write times jitter on a loaded machine (a late tick carries the ramp of the time it missed):
    # 0.1 s of slack on each window; without the clutch ten ticks would move 36 degrees.
    for i in range(len(log) - 10):
        span = times[i + 10] - times[i]
        assert np.abs(ramp[i + 10] - ramp[i]).max() <= 1.3 * 45.0 * (span + 0.1)
    # The clutch, not the velocity clamp, limited every step.
    assert clamps_while_engaging == 0
    assert np.all(np.abs(np.diff(ramp, axis=0)) <= bioloid.max_speed_dps * dt + 1e-9)
    assert t_engaged - t_engage > 0.2          # it did ramp (the pose was tens of degrees away)
    # Engaged: the robot follows the live targets (shoulder pitches move with the drumming).
    cmd = np.array([x for _, x in follow])
    arms = [bioloid.joint_names.index(n) for n in ("l_shoulder_pitch", "r_shoulder_pitch")
            if n in bioloid.joint_names] or [0, 1]
    assert np.ptp(cmd[:, arms], axis=0).min() > 5.0
    live = mirror.live.latest().targets_deg
    assert np.nanmax(np.abs(cmd[-1] - live)) < 25.0


def _send_frames(sock, addr, clip, start, count, rate_hz, seq0, lost=False) -> float:
    """Send ``count`` frames at ``rate_hz``; returns the monotonic time just before the last was sent."""
    last = time.monotonic()
    for k in range(count):
        i = (start + k) % clip.n_frames
        doc = {"seq": seq0 + k, "joint_set": "kinect_v1"}
        if lost:
            doc["valid"] = False
        else:
            doc["joints"] = {n: clip.positions[i, j].tolist() for j, n in enumerate(clip.joint_set.joints)}
        last = time.monotonic()
        sock.sendto(json.dumps(doc).encode(), addr)
        time.sleep(1.0 / rate_hz)
    return last


def test_udp_on_servo_emulator_follows_and_watchdog_holds_on_tracking_loss(bioloid):
    from core.io.dynamixel.emulator import ServoEmulator
    from core.io.dynamixel.sink import sink_for_port

    clip = DemoPerformer(seed=2, seconds=6, lost_rate=0.0, glitches=False).clip()
    with ServoEmulator(protocol=1, ids=bioloid.servo_ids, return_delay_us=0, realtime=True) as emu:
        sink = RecordingSink(sink_for_port(emu.device_path, bioloid, latency_ms=25.0, tick_budget_s=0.004))
        # A 0.5 s watchdog: the test's own sender may stall a little on a loaded machine.
        engine = PlaybackEngine(bioloid, [sink], watchdog_s=0.5)
        source = open_source("udp://127.0.0.1:0")
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        engine.start()
        mirror = Mirror(source, bioloid, engine, engage_speed_dps=90.0)
        try:
            mirror.start(engage=True)
            last_fresh = _send_frames(sender, source.bound, clip, 60, 150, 60.0, 0)      # 2.5 s of drumming
            assert mirror.clutch == ENGAGED, mirror.status()
            assert engine.state.watchdog == "ok"
            live = mirror.live.latest().targets_deg
            cmd = engine.state.commanded_deg
            assert np.nanmax(np.abs(cmd - live)) < 20.0
            # The servos got those goals: a Sync Write on the bus carries exactly a pose the engine wrote.
            pkt = emu.packets(instruction=0x83)[-1]
            body = pkt.params[2:]
            sent = {body[k]: body[k + 1] | (body[k + 2] << 8) for k in range(0, len(body), 3)}
            on_bus = np.array([sent[sid] for sid in bioloid.servo_ids])
            recent = [bioloid.degrees_to_positions(x) for _, x in sink.log()[-20:]]
            assert any(np.array_equal(on_bus, r) for r in recent)
            # Tracking lost (the tracker says so): hold within the watchdog time, then ease to rest.
            _send_frames(sender, source.bound, clip, 0, 20, 60.0, 1000, lost=True)
            assert _wait(lambda: engine.state.watchdog == "hold", 10.0)
            held = engine.state.commanded_deg.copy()
            time.sleep(0.3)
            if engine.state.watchdog == "hold":
                np.testing.assert_allclose(engine.state.commanded_deg, held, atol=1e-9)
            assert _wait(lambda: engine.state.watchdog == "easing", 20.0)
            # Never before watchdog + 1 s after the last fresh frame (received no earlier than it was sent;
            # the checks above may have taken a while on a loaded machine, so that is the reference).
            assert time.monotonic() - last_fresh >= 1.5 - 0.05
            # Silence (no packets at all) keeps it easing; tracking back blends in again.
            time.sleep(0.3)
            _send_frames(sender, source.bound, clip, 60, 60, 60.0, 2000)
            assert _wait(lambda: engine.state.watchdog == "ok", 10.0)
            assert engine.state.counters["watchdog_trips"] == 1
            assert source.stats().lost_frames == 20 and mirror.lost_frames >= 1
        finally:
            mirror.stop()
            engine.shutdown()
            sender.close()
            source.close()


def test_disengage_freezes_while_frames_keep_coming(bioloid):
    from core.playback.sink import SinkStatus

    class NullSink:
        name = "null"

        def open(self): pass
        def write(self, targets, t): pass
        def torque_off(self): pass
        def status(self): return SinkStatus(connected=True, torque_on=True)
        def close(self): pass

    engine = PlaybackEngine(bioloid, [NullSink()], watchdog_s=0.2)
    source = open_source("demo://?seconds=4&seed=3&rate=2")
    engine.start()
    mirror = Mirror(source, bioloid, engine, engage_speed_dps=200.0)
    try:
        mirror.start()
        assert _wait(lambda: mirror.clutch == ENGAGED, 5.0)
        mirror.disengage()
        assert mirror.clutch == DISENGAGED and engine.state.mode == "hold"
        frozen = engine.state.commanded_deg.copy()
        puts = mirror.puts
        time.sleep(0.5)
        np.testing.assert_allclose(engine.state.commanded_deg, frozen, atol=1e-9)
        assert mirror.puts == puts and mirror.frames > 0
        assert engine.state.watchdog == "off"
        mirror.engage()
        assert engine.state.mode == "mirror"
    finally:
        mirror.stop()
        engine.shutdown()
        source.close()

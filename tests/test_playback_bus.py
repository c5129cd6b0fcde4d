"""The engine on the real dynamixel_sdk against the servo emulator (pty), and on the MuJoCo preview.

E-stop puts torque-off packets on the bus; a silent servo or an unplugged
port mid-playback ends in a safe stop with a clear status, never a crash.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from core.playback.engine import PlaybackEngine
from core.playback.safety import SafetyConfig
from core.playback.state import Mode
from core.robot import load_profile
from tests.test_playback_engine import wave
from tests.test_playback_sinks import RecordingSink, SinePlayer

emulator = pytest.importorskip("core.io.dynamixel.emulator")
dxl_sink = pytest.importorskip("core.io.dynamixel.sink")

PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)
REPO = Path(__file__).resolve().parent.parent
BROADCAST = 254
WRITE = 3
TORQUE_ENABLE_AX12 = 24
#: Reply-timeout slack: the 2-core test machine is shared, so the emulator
#: thread may answer many milliseconds late.
LATENCY_MS = 30


def torque_off_broadcasts(emu, since: float) -> list:
    return [p for p in emu.packets(since=since, instruction=WRITE)
            if p.servo_id == BROADCAST and p.params[:2] == bytes([TORQUE_ENABLE_AX12, 0]) and p.valid]


@pytest.fixture
def bus():
    emu = emulator.ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True).start()
    made: list[PlaybackEngine] = []

    def engine(category: int = 0, extra_sinks=(), **kw) -> tuple[PlaybackEngine, object]:
        # The sink `play` builds for an emulator's pty (patient open, "silent" only after 1 s).
        sink = dxl_sink.sink_for_port(emu.device_path, PROFILE, latency_ms=LATENCY_MS,
                                      tick_budget_s=0.005 + LATENCY_MS / 1000)
        e = PlaybackEngine(PROFILE, [sink, *extra_sinks], estop_category=category, **kw)
        made.append(e)
        e.start()
        return e, sink

    yield emu, engine
    for e in made:
        e.shutdown()
    emu.stop()


def test_estop_during_playback_puts_torque_off_on_the_bus(bus):
    emu, engine = bus
    eng, sink = engine(category=0)
    eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(5)
    assert eng.wait_until(lambda s: s.t > 0.5, 20)
    assert all(emu.torque_states().values())
    since = time.monotonic()
    eng.emergency_stop("test").result(5)
    # The future resolves after the engine thread sent the broadcast: it is on the wire.
    assert emu.wait_for_packet(lambda p: p in torque_off_broadcasts(emu, since), timeout=1.0, since=since)
    assert not any(emu.torque_states().values())
    # Latched: no goal positions reach the bus any more.
    last = time.monotonic()
    t = eng.state.t
    assert eng.wait_until(lambda s: s.t > t + 0.3, 20)
    sync_writes = [p for p in emu.packets(since=last) if p.instruction == 0x83]
    assert sync_writes == []
    assert eng.state.mode == Mode.ESTOP and eng.state.estop_latched


def test_after_a_stop_the_servos_are_still_read_so_alarms_stay_visible(bus):
    emu, engine = bus
    eng, sink = engine(category=0)
    eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(5)
    assert eng.wait_until(lambda s: s.t > 0.3, 20)
    eng.emergency_stop("test").result(5)
    since = time.monotonic()
    emu.set_alarm(5, "overheat")      # the operator must still see this after the stop
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and len(emu.packets(since=since, instruction=0x02)) < 10:
        time.sleep(0.05)
    reads = [p for p in emu.packets(since=since) if p.instruction == 0x02]   # READ_DATA
    assert len(reads) >= 10                                                 # status keeps being polled
    assert not any(emu.torque_states().values())                            # and nothing moved
    assert [p for p in emu.packets(since=since) if p.instruction == 0x83] == []
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and not any(a.kind == "overheat" for a in sink.status().alarms):
        time.sleep(0.05)
    assert any(a.kind == "overheat" and "5" in a.source for a in sink.status().alarms)


def test_a_silent_servo_mid_playback_stops_safely_and_says_which(bus):
    emu, engine = bus
    preview = RecordingSink("preview", N)
    eng, sink = engine(category=1, extra_sinks=[preview], safety=SafetyConfig(torque_off_delay_s=0.3))
    eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(5)
    assert eng.wait_until(lambda s: s.t > 0.3, 20)
    emu.make_silent(7)
    assert eng.wait_until(lambda s: s.estop_latched, 20)
    state = eng.state
    assert state.estop_reason.startswith(sink.name)
    assert "servo 7" in state.estop_reason
    assert any(f.source == sink.name and f.fatal for f in state.faults)
    # Category 1: the preview held, then every sink was torqued off; the engine lives on.
    assert eng.wait_until(lambda s: s.stop_phase == "torque_off", 20)
    assert preview.count("torque_off") == 1
    t = eng.state.t
    assert eng.wait_until(lambda s: s.t > t + 0.2, 20) and eng.running
    # The servos that still answer got the broadcast torque off.
    states = emu.torque_states()
    assert not any(v for sid, v in states.items() if sid != 7)
    with pytest.raises(Exception, match="cannot re-arm"):
        eng.rearm().result(5)


def test_a_closed_port_mid_playback_stops_safely(bus):
    emu, engine = bus
    preview = RecordingSink("preview", N)
    eng, sink = engine(category=0, extra_sinks=[preview])
    eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(5)
    assert eng.wait_until(lambda s: s.t > 0.3, 20)
    emu.close_port()
    assert eng.wait_until(lambda s: s.estop_latched, 20)
    state = eng.state
    assert state.estop_reason.startswith(sink.name)
    assert eng.wait_until(lambda s: not dict(s.sinks)[sink.name].connected, 20)
    assert preview.count("torque_off") == 1
    t = eng.state.t
    assert eng.wait_until(lambda s: s.t > t + 0.2, 20) and eng.running
    with pytest.raises(Exception, match="not connected"):
        eng.rearm().result(5)


def _cli(args: list[str], **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.Popen([sys.executable, "-m", "core", "play", *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def test_cli_plays_on_the_emulator_and_eases_to_rest(tmp_path):
    motion = tmp_path / "wave.json"
    motion.write_text(wave().to_json())
    with emulator.ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True) as emu:
        proc = _cli([str(motion), "--sink", f"dynamixel:{emu.device_path},protocol=1,latency_ms={LATENCY_MS}", "--seconds", "1",
                     "--amplitude", "0.5"])
        out, _ = proc.communicate(timeout=60)
        assert proc.returncode == 0, out
        # (A status read the loaded machine made late is a non-fatal note, not a fault that stops.)
        assert "summary:" in out and "EMERGENCY STOP" not in out
        start = out.split("summary:")[0]                 # what it said when it started
        assert "real-time scheduling: granted" in start or "real-time scheduling: refused" in start
        assert sum(1 for p in emu.packets(instruction=0x83)) > 50      # Sync Writes, one a tick
        assert not any(emu.torque_states().values())                   # closed: torque off


def test_cli_ctrl_c_is_an_emergency_stop(tmp_path):
    motion = tmp_path / "wave.json"
    motion.write_text(wave().to_json())
    with emulator.ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True) as emu:
        proc = _cli([str(motion), "--sink", f"dynamixel:{emu.device_path},latency_ms={LATENCY_MS}", "--estop-category", "0"])
        line = proc.stdout.readline()
        assert line.startswith("playing"), line
        time.sleep(0.5)
        since = time.monotonic()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
        assert proc.returncode == 130, out
        assert "EMERGENCY STOP: Ctrl-C" in out
        assert torque_off_broadcasts(emu, since)


def test_cli_unplugged_port_mid_playback_ends_with_a_clear_fault(tmp_path):
    motion = tmp_path / "wave.json"
    motion.write_text(wave().to_json())
    with emulator.ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True) as emu:
        proc = _cli([str(motion), "--sink", f"dynamixel:{emu.device_path},latency_ms={LATENCY_MS}",
                     "--estop-category", "0", "--seconds", "30"])
        line = proc.stdout.readline()
        assert line.startswith("playing"), line
        time.sleep(0.3)
        emu.close_port()
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert f"EMERGENCY STOP: dynamixel:{emu.device_path}" in out
    assert "fault at t=" in out and "summary:" in out


def test_cli_reports_bad_sinks_and_motions_clearly(tmp_path):
    motion = tmp_path / "wave.json"
    motion.write_text(wave().to_json())
    proc = _cli([str(motion), "--sink", "serial:/dev/null"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "expected 'mujoco' or 'dynamixel:PORT" in out
    proc = _cli([str(motion), "--sink", "dynamixel:/dev/does-not-exist", "--seconds", "1"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "/dev/does-not-exist" in out
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    proc = _cli([str(bad), "--sink", "mujoco"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "bad.json" in out and "not a learned motion" in out


def test_a_motion_plays_on_the_mujoco_preview():
    mujoco_sink = pytest.importorskip("core.io.mujoco_sink")
    sink = mujoco_sink.MujocoSink(PROFILE)
    eng = PlaybackEngine(PROFILE, [sink], estop_category=0)
    eng.start()
    try:
        eng.play(wave()).result(5)
        roll = PROFILE.joint_names.index("r_shoulder_roll")
        assert eng.wait_until(lambda s: s.commanded_deg[roll] > 40.0, 30)
        state = eng.state
        measured = dict(state.sinks)["mujoco"].measured_deg
        # The simulated arm follows the commanded angle (position servos lag a little).
        assert abs(measured[roll] - state.commanded_deg[roll]) < 15.0
        frame = sink.render()
        assert frame.shape == (240, 320, 3) and frame.std() > 1.0
        eng.emergency_stop("preview test").result(5)
        assert not sink.preview.torque_enabled
    finally:
        eng.shutdown()

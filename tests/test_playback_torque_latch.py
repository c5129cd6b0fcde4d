"""Torque state is part of the e-stop latch (issue 15, item 4).

An external ``core estop`` (or servos that lost power) switched torque off under a
running ``play``: the engine kept writing goals to limp servos, exited 0 with "no
faults", and on firmware where a goal write re-enables torque undid the stop
within one tick. Now the engine latches before its next goal write, on every
firmware, and ``play`` exits non-zero with the reason.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from core.io.dynamixel import raw_stop
from core.io.dynamixel.emulator import ServoEmulator
from core.io.dynamixel.sink import sink_for_port
from core.playback.engine import PlaybackEngine
from core.playback.state import Mode
from core.robot import load_profile
from tests.test_playback_sinks import RecordingSink, SinePlayer

pytestmark = pytest.mark.timeout(120)

PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)
REPO = Path(__file__).resolve().parent.parent
SYNC_WRITE = 0x83


def external_estop(emu) -> float:
    """What ``core estop`` sends first, from a descriptor of its own (another program)."""
    return raw_stop.broadcast_torque_off(emu.device_path, 1_000_000, 1)


@pytest.mark.parametrize("goal_enables_torque", [False, True])
def test_an_external_estop_latches_the_engine_before_its_next_goal(goal_enables_torque):
    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, return_delay_us=0, realtime=True) as emu:
        emu.set_goal_enables_torque(goal_enables_torque)
        servos = sink_for_port(emu.device_path, PROFILE, latency_ms=25.0, tick_budget_s=0.035)
        preview = RecordingSink("preview", N)
        eng = PlaybackEngine(PROFILE, [preview, servos], estop_category=1).start()
        try:
            eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(10)
            assert eng.wait_until(lambda s: s.t > 0.3, 30)
            assert all(emu.torque_states().values())
            # Like `core estop`, broadcast again while the engine has not latched: a broadcast that
            # lands between the engine's torque check and its goal write can be undone by that goal
            # on goal-enables-torque firmware (about 1 tick in 100); the next one is then seen.
            for _ in range(20):
                sent = external_estop(emu)
                if eng.wait_until(lambda s: s.estop_latched, 1.0):
                    break
            assert eng.state.estop_latched
            state = eng.state
            assert state.estop_reason.startswith(f"{servos.name}: torque_lost: servo ")
            assert "torque OFF although it was on" in state.estop_reason
            assert any(f.kind == "torque_lost" and f.fatal for f in state.faults)
            # Not one goal reached the bus after the engine could have seen the stop, so torque
            # stays off on every firmware; the category-1 hold goes on for the preview only.
            later = [p for p in emu.packets(since=sent, instruction=SYNC_WRITE) if p.params[0] == 30]
            assert len(later) <= 1       # at most the one already on its way when the broadcast came
            t = eng.state.t
            assert eng.wait_until(lambda s: s.t > t + 0.5, 30)
            assert not any(emu.torque_states().values())
            assert eng.wait_until(lambda s: s.stop_phase == "torque_off", 30)
            assert preview.count("torque_off") == 1
            # Re-arm (the operator's decision) starts again from where the servos are.
            eng.rearm().result(10)
            assert eng.wait_until(lambda s: s.mode == Mode.HOLD and all(emu.torque_states().values()), 30)
        finally:
            eng.shutdown()


def test_a_goal_that_slipped_through_is_caught_at_the_next_tick():
    """The one race left: the broadcast lands between the torque check and the goal write.
    On goal-enables-torque firmware that goal switches torque back on; ``core estop``
    then reads it back on and forces it off again, and the engine latches on that."""
    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, return_delay_us=0, realtime=True) as emu:
        emu.set_goal_enables_torque(True)
        servos = sink_for_port(emu.device_path, PROFILE, latency_ms=25.0, tick_budget_s=0.035)
        eng = PlaybackEngine(PROFILE, [servos], estop_category=0).start()
        try:
            eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(10)
            assert eng.wait_until(lambda s: s.t > 0.3, 30)
            proc = subprocess.run([sys.executable, "-m", "core", "estop", "--port", emu.device_path],
                                  cwd=REPO, capture_output=True, text=True, timeout=60)
            assert proc.returncode == 0, proc.stdout + proc.stderr
            assert eng.wait_until(lambda s: s.estop_latched, 30)
            assert "torque" in eng.state.estop_reason
            t = eng.state.t
            assert eng.wait_until(lambda s: s.t > t + 0.3, 30)
            assert not any(emu.torque_states().values())
        finally:
            eng.shutdown()


def test_a_simulated_sink_whose_torque_goes_off_latches_too():
    """The check is the safety layer's, for every sink: torque seen on, then off unasked."""
    sink = RecordingSink("rec", N)
    eng = PlaybackEngine(PROFILE, [sink], estop_category=0, realtime=False).start_stepped()
    for _ in range(5):
        eng.tick_once()
    sink.torque = False                 # somebody else switched it off
    eng.tick_once()
    state = eng.tick_once()
    assert state.estop_latched and state.estop_reason.startswith("rec: torque_lost")
    n = len(sink.writes())
    for _ in range(5):
        eng.tick_once()
    assert len(sink.writes()) == n
    eng.shutdown()


def test_play_exits_nonzero_and_says_why_after_an_external_estop(tmp_path):
    from tests.test_playback_engine import wave

    motion = tmp_path / "wave.json"
    motion.write_text(wave().to_json())
    env = dict(os.environ, PYTHONPATH=str(REPO))
    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True) as emu:
        emu.set_goal_enables_torque(True)
        proc = subprocess.Popen([sys.executable, "-m", "core", "play", str(motion), "--sink",
                                 f"dynamixel:{emu.device_path},latency_ms=25", "--seconds", "60"],
                                cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            line = proc.stdout.readline()
            assert line.startswith("playing"), line
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not all(emu.torque_states().values()):
                time.sleep(0.05)
            est = subprocess.run([sys.executable, "-m", "core", "estop", "--port", emu.device_path],
                                 cwd=REPO, capture_output=True, text=True, timeout=60)
            out, _ = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert est.returncode == 0, est.stdout + est.stderr
        assert proc.returncode == 1, out
        assert f"EMERGENCY STOP: dynamixel:{emu.device_path}: torque_lost: servo" in out
        assert not any(emu.torque_states().values())


def test_an_engine_started_latched_never_powers_the_servos():
    # The app's stop outlives one engine (Connect while latched rebuilds it): latched after
    # start(), the first tick's goal write turned torque on for the category-1 ramp and hold.
    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, return_delay_us=0, realtime=True) as emu:
        servos = sink_for_port(emu.device_path, PROFILE, latency_ms=25.0, tick_budget_s=0.035)
        eng = PlaybackEngine(PROFILE, [RecordingSink("preview", N), servos], estop_category=1)
        eng.start(latched="operator pressed the Escape key")
        try:
            assert eng.state.estop_latched and eng.state.mode == Mode.ESTOP
            assert eng.state.estop_reason == "operator pressed the Escape key"
            assert eng.wait_until(lambda s: s.t > 1.0, 30)     # past the ramp and hold of a category-1 stop
            assert not any(emu.torque_states().values())
            assert not [p for p in emu.packets(instruction=SYNC_WRITE) if p.params[0] == 30]   # no goal at all
            assert eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).exception(10) is not None
            eng.rearm().result(10)
            assert eng.wait_until(lambda s: s.mode == Mode.HOLD and all(emu.torque_states().values()), 30)
        finally:
            eng.shutdown()

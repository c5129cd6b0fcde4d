"""SIGHUP and SIGTERM end a command as Ctrl-C does: an emergency stop, torque off.

A closed terminal or a dropped SSH session sends SIGHUP, whose default action killed
``play`` at once: the servos held their last goals under torque with nobody in control.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from core.cli._engine_run import StopSignal, stop_signals_as_interrupt
from core.io.dynamixel.emulator import ServoEmulator
from core.robot import load_profile

pytestmark = pytest.mark.timeout(180)

REPO = Path(__file__).resolve().parent.parent
PROFILE = load_profile("bioloid")


@pytest.mark.parametrize("at_once", [False, True])      # True: while play still sets up, before its run loop
@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGTERM])
def test_play_stops_with_torque_off_on_hangup_or_term(tmp_path, sig, at_once):
    from tests.test_playback_engine import wave

    motion = tmp_path / "wave.json"
    motion.write_text(wave().to_json())
    env = dict(os.environ, PYTHONPATH=str(REPO))
    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True) as emu:
        proc = subprocess.Popen([sys.executable, "-m", "core", "play", str(motion), "--sink",
                                 f"dynamixel:{emu.device_path},latency_ms=25", "--seconds", "60",
                                 "--no-realtime", "--status-every", "0"],
                                cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            line = proc.stdout.readline()
            assert line.startswith("playing"), line
            if not at_once:
                deadline = time.monotonic() + 60
                while time.monotonic() < deadline and not all(emu.torque_states().values()):
                    time.sleep(0.05)
                assert all(emu.torque_states().values())
            proc.send_signal(sig)
            out, _ = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 130, out
        assert not any(emu.torque_states().values())
        assert f"EMERGENCY STOP: {signal.Signals(sig).name}" in out


def test_an_ignored_hangup_stays_ignored_and_handlers_are_restored():
    before = signal.getsignal(signal.SIGHUP), signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGHUP, signal.SIG_IGN)          # what nohup does
        with stop_signals_as_interrupt():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            with pytest.raises(StopSignal, match="SIGTERM"):
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(1.0)                                # the handler runs between bytecodes
        assert signal.getsignal(signal.SIGTERM) is before[1]
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
        with stop_signals_as_interrupt():
            with pytest.raises(StopSignal, match="terminal or session closed"):
                os.kill(os.getpid(), signal.SIGHUP)
                time.sleep(1.0)
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGHUP, before[0])
        signal.signal(signal.SIGTERM, before[1])


def test_an_interrupt_no_command_handles_still_stops_every_running_engine(capsys):
    # The last line of defence in core.cli._run: an interrupt between two statements of a command's
    # setup ended the process with the engine thread killed and the servos under torque.
    import argparse

    from core.cli import _run
    from core.io.dynamixel.sink import sink_for_port
    from core.playback.engine import PlaybackEngine
    from tests.test_playback_engine import wave

    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True) as emu:
        def command(_args):
            engine = PlaybackEngine(PROFILE, [sink_for_port(emu.device_path, PROFILE, latency_ms=25.0)],
                                    realtime=False).start()
            engine.play(wave()).result(10)
            assert engine.wait_until(lambda s: all(emu.torque_states().values()), 30)
            raise KeyboardInterrupt          # no command code handles it

        assert _run(argparse.Namespace(func=command)) == 130
        # The torque-off bytes are on the pty when _run returns; the emulator's thread reads them a
        # moment later (a real servo within microseconds): read back once it had the time.
        from tests.waiting import wait_until

        assert wait_until(lambda: not any(emu.torque_states().values()), 5.0), emu.torque_states()
    assert "EMERGENCY STOP: Ctrl-C" in capsys.readouterr().out

"""``game --mode copy``: an emergency stop during the robot's demonstration ends the round unscored.

After the latch the command went on to score the partial take (the control room's Copy me has its
own test, tests/test_app_game.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from core.io.dynamixel.emulator import ServoEmulator
from core.io.library import Library, Motion
from core.robot import load_profile
from tests.test_playback_engine import wave

pytestmark = pytest.mark.timeout(180)

REPO = Path(__file__).resolve().parent.parent
PROFILE = load_profile("bioloid")


def test_an_estop_during_copy_me_ends_the_round_unscored(tmp_path):
    lib = Library(path=tmp_path / "g.upglib")
    slow = wave(name="bow")
    slow.duration = 20.0                                   # long enough to stop during it
    lib.add(Motion.from_model("bow", slow))
    lib.save()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True) as emu:
        proc = subprocess.Popen([sys.executable, "-m", "core", "game", "--library", str(lib.path), "--mode", "copy",
                                 "--source", "demo://", "--sink", f"dynamixel:{emu.device_path},latency_ms=25",
                                 "--no-realtime"], cwd=REPO, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        try:
            line = ""
            while not line.startswith("copy me: 'bow'"):
                line = proc.stdout.readline()
                assert line, proc.communicate(timeout=60)
            time.sleep(1.0)                                # the robot is demonstrating
            est = subprocess.run([sys.executable, "-m", "core", "estop", "--port", emu.device_path],
                                 cwd=REPO, capture_output=True, text=True, timeout=60)
            out, _ = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert est.returncode == 0, est.stdout + est.stderr
    assert "stopped by the emergency stop: not scored" in out, out
    assert "score " not in out.split("stopped by the emergency stop")[1]
    assert proc.returncode == 1, out

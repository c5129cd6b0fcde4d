"""``python -m core game``: teach the demo vocabulary, bind gestures, play a bound motion on the emulator."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from core.io.library import Library, Motion
from core.robot import load_profile
from tests.test_playback_engine import wave

REPO = Path(__file__).resolve().parent.parent
PROFILE = load_profile("bioloid")


def _game(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", "game", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture
def show(tmp_path) -> Path:
    lib = Library(path=tmp_path / "show.upglib")
    lib.add(Motion(name="bow", model=wave(name="bow")))
    lib.save()
    return lib.path


def test_teach_and_bind_are_saved_and_bad_bindings_are_refused(show):
    r = _game("--library", str(show), "--teach-demo", "--bind", "wave=bow", "--bind", "raise=stop")
    assert r.returncode == 0, r.stderr
    assert "wave         3 takes symmetric -> bow" in r.stdout and "raise        3 takes -> stop" in r.stdout
    lib = Library.load(show)
    assert lib.gestures.get("wave").response == "bow" and len(lib.gestures.null_takes) > 0
    before = show.read_bytes()
    for bad, message in ((["--bind", "clap=bow"], "no gesture 'clap'"), (["--bind", "wave=dance"], "no motion 'dance'"),
                         (["--bind", "wave"], "expected GESTURE=MOTION")):
        r = _game("--library", str(show), *bad)
        assert r.returncode == 2 and message in r.stderr
        assert show.read_bytes() == before


def test_a_library_that_does_not_exist_is_named_not_read_as_empty(tmp_path):
    missing = tmp_path / "shwo.upglib"
    for args in ([], ["--mode", "copy", "--sink", "mujoco"]):
        r = _game("--library", str(missing), *args)
        assert r.returncode == 2 and f"{missing}: no such library" in r.stderr, r.stdout + r.stderr
    assert not missing.exists()
    assert _game("--library", str(missing), "--teach-demo").returncode == 0 and missing.exists()


def test_command_mode_needs_a_vocabulary(show):
    r = _game("--library", str(show), "--mode", "command", "--sink", "mujoco", "--seconds", "1")
    assert r.returncode == 2 and "needs gestures and idle/random (null) takes" in r.stderr


@pytest.mark.slow
def test_command_mode_plays_the_bound_motion_when_the_demo_waves(show):
    emulator = pytest.importorskip("core.io.dynamixel.emulator")
    assert _game("--library", str(show), "--teach-demo", "--bind", "wave=bow").returncode == 0
    with emulator.ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True) as emu:
        r = _game("--library", str(show), "--mode", "command", "--source",
                  "demo://?script=gestures&seconds=20&seed=3&loop=0", "--seconds", "26",
                  "--sink", f"dynamixel:{emu.device_path},latency_ms=100", "--no-realtime")
    assert "wave (" in r.stdout and "-> played 'bow'" in r.stdout, r.stdout + r.stderr

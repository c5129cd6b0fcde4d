"""Ctrl-C (SIGTERM, SIGHUP) ends a ``record`` take and saves it; a second one during the save rescues it.

Before, the KeyboardInterrupt escaped the wait loop before the take was stopped and
saved: ``--seconds inf`` (record until Ctrl-C) always ended with nothing.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from core.io.formats import load_skeleton
from core.io.library.library import Library
from core.io.library.lock import library_lock

pytestmark = pytest.mark.timeout(180)

REPO = Path(__file__).resolve().parent.parent
#: Long enough for the demo source to deliver frames before the signal (not a speed claim).
RECORD_FOR_S = 2.0


def _start(output: str, tmp_path: Path, *extra: str) -> subprocess.Popen:
    """``record --seconds inf`` from demo://, once it has said it records."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "core", "record", "--seconds", "inf", "-o", output,
                             "--autosave-dir", str(tmp_path / "autosave"), *extra],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = ""
    while not line.startswith("recording"):       # a "note:" line about long takes comes first
        line = proc.stdout.readline()
        assert line, proc.communicate(timeout=60)
    time.sleep(RECORD_FOR_S)
    return proc


def _finish(proc: subprocess.Popen) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_saves_the_take_to_a_file(tmp_path, sig):
    proc = _start("take.csv", tmp_path)
    proc.send_signal(sig)
    out, err = _finish(proc)
    assert proc.returncode == 0, (out, err)
    clip = load_skeleton(tmp_path / "take.csv")
    assert clip.n_frames > 0
    assert "ended early by" in out
    assert not list((tmp_path / "autosave").glob("rec-*")), "the autosave copy is removed once saved"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP])
def test_ctrl_c_saves_the_take_to_a_library(tmp_path, sig):
    proc = _start("show.upglib::take", tmp_path)
    proc.send_signal(sig)
    out, err = _finish(proc)
    assert proc.returncode == 0, (out, err)
    motion = Library.load(tmp_path / "show.upglib").get("take")
    assert motion.recording is not None and motion.recording.n_frames > 0


@pytest.mark.parametrize("with_sound", [False, True])
def test_second_ctrl_c_during_the_save_rescues_the_take(tmp_path, with_sound):
    lib = tmp_path / "show.upglib"
    extra = ()
    if with_sound:     # the take's sound was lost with the second Ctrl-C: now it goes beside the CSV
        from tests.sound_support import write_tone

        extra = ("--audio-input", f"file:{write_tone(tmp_path / 'mic.wav', seconds=30.0, samplerate=16000)}")
    with library_lock(lib):          # another program is saving: record's save has to wait
        proc = _start(f"{lib}::take", tmp_path, *extra)
        proc.send_signal(signal.SIGINT)
        seen = []
        while not any(line.startswith("waiting:") for line in seen):
            line = proc.stderr.readline()
            assert line, ("record never waited for the library", seen, _finish(proc))
            seen.append(line)
        proc.send_signal(signal.SIGINT)
        out, err = _finish(proc)
    assert proc.returncode == 130, (out, err)
    assert not lib.exists(), "an abandoned save leaves the library as it was"
    rescued = list(tmp_path.glob("take-unsaved-*.csv"))
    assert len(rescued) == 1, (out, err)
    clip = load_skeleton(rescued[0])
    assert clip.n_frames > 0
    assert str(rescued[0].resolve()) in err and "library" in err
    heard = rescued[0].with_suffix(".wav")
    assert heard.is_file() == with_sound, (out, err)
    if with_sound:
        import soundfile

        info = soundfile.info(str(heard))
        assert abs(info.duration - clip.duration) < 0.2 and info.samplerate == 16000
        assert str(heard) in err and "--set-sound" in err


def test_a_source_that_fails_mid_take_keeps_what_came_before(tmp_path, monkeypatch, capsys):
    # The take was thrown away with the source's error: "nothing is lost" means the frames before it.
    from core.cli import main
    from core.demo import DemoPerformer
    from core.sources.replay import ClipReplaySource

    class Breaks(ClipReplaySource):
        def _accept(self, frame, received_at=None, seq=None):
            if self._accepted == 30:
                raise ConnectionResetError("the sender went away")
            super()._accept(frame, received_at, seq)

    clip = DemoPerformer(seconds=10.0).clip()
    monkeypatch.setattr("core.sources.registry.open_source",
                        lambda url, **kw: Breaks(clip, url, rate=8.0).open())
    out = tmp_path / "take.csv"
    assert main(["record", "--source", "demo://", "--seconds", "30", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "the source failed during the take" in err and "the sender went away" in err
    assert load_skeleton(out).n_frames == 30

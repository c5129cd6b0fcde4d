"""``python -m core show``: soundtracks and shows stored in a library, a show played on the MuJoCo preview with
the WAV output (speech mixed in), voice commands from a file input."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import soundfile as sf

from core.io.library import Library, Motion
from core.sound.shows import SayEvent
from tests.sound_support import write_tone
from tests.test_playback_engine import wave

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed")


def core(*args, timeout=240):
    return subprocess.run([sys.executable, "-m", "core", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def test_store_a_sound_define_a_show_and_play_it_with_speech(tmp_path):
    lib_path = tmp_path / "show.upglib"
    lib = Library(path=lib_path)
    lib.add(Motion.from_model("wave", wave()))
    lib.add(Motion.from_model("bow", wave(goal=30.0, name="bow")))
    lib.save()
    write_tone(tmp_path / "wave.flac", seconds=1.5, samplerate=16000)
    (tmp_path / "broken.mp3").write_bytes(b"ID3" + bytes(200))
    before = lib_path.read_bytes()
    bad = core("show", f"{lib_path}::wave", "--set-sound", tmp_path / "broken.mp3")
    assert bad.returncode == 2 and "broken.mp3" in bad.stderr and lib_path.read_bytes() == before
    assert core("show", f"{lib_path}::wave", "--set-sound", tmp_path / "wave.flac").returncode == 0
    r = core("show", f"{lib_path}::opening", "--define", "wave", "bow", "--say", "2:0.2:en-gb:hello everybody")
    assert r.returncode == 0, r.stderr
    back = Library.load(lib_path)
    assert back.sounds["wave"].filename == "wave.flac"
    assert [i.motion for i in back.shows["opening"].items] == ["wave", "bow"]
    assert back.shows["opening"].items[1].say == [SayEvent(0.2, "hello everybody", "en-gb")]
    out = tmp_path / "heard.wav"
    r = core("show", f"{lib_path}::opening", "--sink", "mujoco", "--audio", f"wav:{out}", "--no-realtime",
             "--status-every", "0")
    assert r.returncode == 0, r.stderr
    assert "item 1/2: wave" in r.stdout and "item 2/2: bow" in r.stdout and "no faults" in r.stdout
    first, sr = sf.read(str(out))
    assert sr == 16000 and abs(len(first) - 1.5 * sr) < 10           # the soundtrack, whole
    speech, sr2 = sf.read(str(tmp_path / "heard.2.wav"))
    assert sr2 == 22050 and abs(speech[: int(0.2 * sr2)]).max() < 1e-3 < abs(speech).max()   # speech at 0.2 s
    assert "motion 'bow' has no soundtrack" not in r.stderr           # it has speech
    assert f"sound written to {out}, {tmp_path / 'heard.2.wav'} (one file per item with sound" in r.stdout


def test_a_motion_whose_sound_is_missing_plays_silently_and_says_so(tmp_path):
    lib_path = tmp_path / "l.upglib"
    lib = Library(path=lib_path)
    lib.add(Motion.from_model("wave", wave()))
    lib.save()
    r = core("show", f"{lib_path}::wave", "--sink", "mujoco", "--audio", f"wav:{tmp_path / 'o.wav'}",
             "--no-realtime", "--status-every", "0")
    assert r.returncode == 0, r.stderr
    assert "warning: motion 'wave' has no soundtrack: it plays silently" in r.stderr
    assert r.stderr.count("silently") == 1, r.stderr          # said once, naming the motion
    assert "no item had a sound, no WAV written" in r.stdout and not (tmp_path / "o.wav").exists()
    bad = core("show", f"{lib_path}::nothing", "--sink", "mujoco", "--audio", "none")
    assert bad.returncode == 2 and "no show or motion 'nothing'" in bad.stderr


def test_voice_stop_from_a_file_input_stops_the_show(tmp_path):
    from core.sound.speech import synthesise

    from core.sound.soundtrack import Soundtrack

    lib_path = tmp_path / "l.upglib"
    lib = Library(path=lib_path)
    lib.add(Motion.from_model("wave", wave()))
    # a 10 s soundtrack keeps the show going (on a loaded machine) until the words have been heard
    lib.set_sound("wave", Soundtrack.from_file(write_tone(tmp_path / "long.wav", seconds=10.0)))
    lib.save()
    x, sr = sf.read(str(synthesise("okay robot stop now", tmp_path / "s.wav")), dtype="float32")
    import numpy as np
    sf.write(str(tmp_path / "voice.wav"), np.concatenate([np.zeros(sr), x, np.zeros(sr)]), sr)
    r = core("show", f"{lib_path}::wave", "--sink", "mujoco", "--audio", f"wav:{tmp_path / 'o.wav'}",
             "--no-realtime", "--status-every", "0", "--voice-input", f"file:{tmp_path / 'voice.wav'}")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "voice: 'stop'" in r.stdout + r.stderr
    # the same words from a phone's WAV stream over HTTP (a local server, bounded)
    from tests.sound_http_server import WavStreamServer

    with WavStreamServer(np.concatenate([np.zeros(sr), x, np.zeros(sr)]), sr, speed=1.0) as server:
        r = core("show", f"{lib_path}::wave", "--sink", "mujoco", "--audio", f"wav:{tmp_path / 'o.wav'}",
                 "--no-realtime", "--status-every", "0", "--voice-input", server.url)
    assert r.returncode == 1 and "voice: 'stop'" in r.stdout + r.stderr, r.stdout + r.stderr


def test_a_bad_stop_threshold_is_refused_before_the_show_starts(tmp_path):
    lib_path = tmp_path / "l.upglib"
    lib = Library(path=lib_path)
    lib.add(Motion.from_model("wave", wave()))
    lib.save()
    write_tone(tmp_path / "v.wav", seconds=0.5)
    r = core("show", f"{lib_path}::wave", "--sink", "mujoco", "--audio", f"wav:{tmp_path / 'o.wav'}",
             "--no-realtime", "--status-every", "0", "--voice-input", f"file:{tmp_path / 'v.wav'}",
             "--stop-word", "robot stop", "--stop-threshold", "5")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "keyword 'robot stop': threshold 5.0 must lie between 0 and 1" in r.stdout + r.stderr
    assert "show 'wave'" not in r.stdout                   # refused before anything played


def test_edit_flags_that_would_be_ignored_are_refused_and_nothing_changes(tmp_path):
    lib_path = tmp_path / "l.upglib"
    lib = Library(path=lib_path)
    lib.add(Motion.from_model("wave", wave()))
    lib.save()
    write_tone(tmp_path / "t.wav", seconds=0.5)
    before = lib_path.read_bytes()
    play = ["--sink", "mujoco", "--no-realtime"]
    for args, message in (
            (["--say", "1:0.5:hello"], "--say belongs to --define"),
            (["--set-sound", tmp_path / "t.wav", "--define", "wave"], "--set-sound and --define cannot be combined"),
            (["--set-sound", tmp_path / "t.wav", "--remove-sound"], "cannot be combined"),
            (["--set-sound", tmp_path / "t.wav", "--sink", "mujoco"], "--set-sound edits the library and exits"),
            # play arguments that could only fail once the show had begun: refused before it starts
            ([*play, "--envelope", "jaw,gain=2", "--audio", "none"], "'jaw' is not a joint of robot 'bioloid'"),
            ([*play, "--audio", f"wav:{tmp_path / 'no' / 'such' / 'o.wav'}"], "does not exist")):
        r = core("show", f"{lib_path}::wave", *args)
        assert r.returncode == 2 and message in r.stderr, (args, r.stderr)
        assert lib_path.read_bytes() == before and r.stdout == "", (args, r.stdout)


def test_remove_sound_on_a_motion_without_one_writes_nothing(tmp_path):
    # It rewrote the library and rotated its .bak: the backup of the version with the sound was lost.
    lib_path = tmp_path / "l.upglib"
    lib = Library(path=lib_path)
    lib.add(Motion.from_model("wave", wave()))
    lib.save()
    lib.set_notes("wave", "again")
    lib.save()
    bak = lib_path.with_name(lib_path.name + ".bak")
    before = lib_path.read_bytes(), bak.read_bytes()
    r = core("show", f"{lib_path}::wave", "--remove-sound")
    assert r.returncode == 0 and "has no soundtrack: nothing to remove" in r.stdout, r.stdout + r.stderr
    assert (lib_path.read_bytes(), bak.read_bytes()) == before
    r = core("show", f"{lib_path}::nosuch", "--remove-sound")
    assert r.returncode == 2 and "nosuch" in r.stderr


def test_with_no_sound_card_the_default_output_plays_the_show_silently_and_says_so(tmp_path):
    from core.sound.outputs import list_devices

    if list_devices():
        pytest.skip("this machine has a sound output device")
    lib_path = tmp_path / "l.upglib"
    lib = Library(path=lib_path)
    lib.add(Motion.from_model("wave", wave()))
    lib.save()
    write_tone(tmp_path / "t.wav", seconds=0.5)
    assert core("show", f"{lib_path}::wave", "--set-sound", tmp_path / "t.wav").returncode == 0
    r = core("show", f"{lib_path}::wave", "--sink", "mujoco", "--no-realtime")    # --audio portaudio, the default
    assert r.returncode == 0, r.stdout + r.stderr
    assert "item 1/1: wave" in r.stdout and "no faults" in r.stdout
    assert "no sound output device found" in r.stderr and "--audio wav:FILE" in r.stderr

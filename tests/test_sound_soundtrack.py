"""Soundtracks: reading the four formats, refusing bad files clearly, storing them in the library."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from core.errors import LibraryError
from core.io.library import Library, Motion
from core.sound.soundtrack import SoundError, Soundtrack
from tests.sound_support import write_tone


@pytest.mark.parametrize("ext,fmt", [("wav", "WAV"), ("flac", "FLAC"), ("ogg", "OGG"), ("mp3", "MP3")])
def test_each_format_is_read_checked_and_streamed_in_blocks(tmp_path, ext, fmt):
    path = write_tone(tmp_path / f"tone.{ext}", seconds=1.5, samplerate=16000, channels=2)
    snd = Soundtrack.from_file(path)
    assert snd.info.format == fmt and snd.info.channels == 2 and snd.info.samplerate == 16000
    blocks = list(snd.blocks(1000))
    assert all(len(b) <= 1000 for b in blocks) and len(blocks) > 10
    total = sum(len(b) for b in blocks)
    assert total == snd.info.frames
    assert abs(total - 24000) < 2400          # lossy codecs pad a little
    assert snd.data == path.read_bytes()      # kept as given, not re-encoded


def test_bad_files_give_a_clear_error_naming_the_file(tmp_path):
    good = write_tone(tmp_path / "good.wav", seconds=1.0).read_bytes()
    cases = {
        "cut.wav": good[:200],                          # truncated WAV
        "text.wav": b"hello, I am not a sound",
        "empty.ogg": b"",
        "half.ogg": write_tone(tmp_path / "x.ogg").read_bytes()[:300] + bytes(500),
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(SoundError) as err:
            Soundtrack.from_file(tmp_path / name)
        assert name in str(err.value)
    write_tone(tmp_path / "tone.aiff", fmt="AIFF")
    with pytest.raises(SoundError, match="tone.aiff: AIFF sound files are not supported"):
        Soundtrack.from_file(tmp_path / "tone.aiff")
    with pytest.raises(SoundError, match="nope.wav: no such file"):
        Soundtrack.from_file(tmp_path / "nope.wav")


def _library(tmp_path) -> Library:
    lib = Library(path=tmp_path / "show.upglib")
    lib.add(Motion(name="wave"))
    lib.add(Motion(name="bow"))
    return lib


def test_sounds_are_stored_with_checksum_and_follow_their_motion(tmp_path):
    lib = _library(tmp_path)
    plain = lib.to_bytes()
    assert "sounds" not in json.loads(zipfile.ZipFile(io.BytesIO(plain)).read("library.json"))
    snd = Soundtrack.from_file(write_tone(tmp_path / "wave.ogg", seconds=2.0))
    lib.set_sound("wave", snd)
    lib.save()
    with zipfile.ZipFile(lib.path) as zf:
        doc = json.loads(zf.read("library.json"))
        (entry,) = doc["sounds"]
        assert entry["motion"] == "wave" and entry["format"] == "OGG" and entry["filename"] == "wave.ogg"
        info = zf.getinfo(entry["member"])
        assert info.compress_type == zipfile.ZIP_STORED
        assert zf.read(entry["member"]) == snd.data
    assert doc["schema_version"] == 1
    back = Library.load(lib.path)
    assert back.sounds["wave"] == snd and back.sounds["wave"].info.frames == snd.info.frames
    back.rename("wave", "hello")
    back.duplicate("hello", "hello again")
    back.remove("bow")
    back.save()
    again = Library.load(lib.path)
    assert set(again.sounds) == {"hello", "hello again"}
    again.set_sound("hello", None)
    again.remove("hello again")
    assert again.sounds == {}


def test_a_corrupt_sound_in_a_library_is_refused_naming_the_motion_and_nothing_changes(tmp_path):
    lib = _library(tmp_path)
    lib.set_sound("wave", Soundtrack.from_file(write_tone(tmp_path / "w.flac")))
    lib.save()
    with zipfile.ZipFile(lib.path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    doc = json.loads(members["library.json"])
    member = doc["sounds"][0]["member"]

    def rewrite(name, members):
        path = tmp_path / name
        with zipfile.ZipFile(path, "w") as zf:
            for k, v in members.items():
                zf.writestr(k, v)
        return path

    flipped = dict(members)
    flipped[member] = members[member][:500] + bytes([members[member][500] ^ 0xFF]) + members[member][501:]
    with pytest.raises(LibraryError, match=r"soundtrack of motion 'wave': member .*checksum mismatch"):
        Library.load(rewrite("flipped.upglib", flipped))
    orphan = dict(members)
    d2 = json.loads(members["library.json"])
    d2["sounds"][0]["motion"] = "ghost"
    orphan["library.json"] = json.dumps(d2).encode()
    with pytest.raises(LibraryError, match="the library has no motion 'ghost'"):
        Library.load(rewrite("orphan.upglib", orphan))
    left = dict(members)
    d3 = json.loads(members["library.json"])
    d3.pop("sounds")
    left["library.json"] = json.dumps(d3).encode()
    with pytest.raises(LibraryError, match="is not listed in field 'sounds'"):
        Library.load(rewrite("left.upglib", left))
    wrong = dict(members)
    d4 = json.loads(members["library.json"])
    d4["sounds"][0]["samplerate"] = 44100
    wrong["library.json"] = json.dumps(d4).encode()
    with pytest.raises(LibraryError, match="field 'samplerate' is 44100, the sound's header says 8000"):
        Library.load(rewrite("wrong.upglib", wrong))
    # A bad file offered as a soundtrack changes nothing: the error comes before the library is touched.
    (tmp_path / "bad.wav").write_bytes(b"RIFF....WAVEjunk")
    before = lib.path.read_bytes()
    with pytest.raises(SoundError, match="bad.wav"):
        lib.set_sound("bow", Soundtrack.from_file(tmp_path / "bad.wav"))
    assert "bow" not in lib.sounds and not lib.dirty and lib.path.read_bytes() == before


def test_a_merging_save_keeps_the_other_programs_soundtrack(tmp_path):
    lib = _library(tmp_path)
    lib.save()
    gui = Library.load(lib.path)
    other = Library.load(lib.path)
    other.add(Motion(name="jump"))
    other.set_sound("jump", Soundtrack.from_file(write_tone(tmp_path / "j.wav")))
    other.save()
    gui.set_sound("wave", Soundtrack.from_file(write_tone(tmp_path / "w.wav", freq=300)))
    gui.save(on_disk_change="merge")
    final = Library.load(lib.path)
    assert set(final.sounds) == {"wave", "jump"}
    assert final.sounds["jump"].filename == "j.wav" and final.sounds["wave"].filename == "w.wav"
    assert np.isfinite(final.sounds["wave"].info.duration)


def test_retraining_into_the_library_keeps_the_motions_soundtrack(tmp_path):
    from core.io.library import save_motion_to_library
    from tests.test_playback_engine import wave

    lib = _library(tmp_path)
    lib.set_sound("wave", Soundtrack.from_file(write_tone(tmp_path / "w.wav")))
    lib.save()
    save_motion_to_library(f"{lib.path}::wave", wave())
    back = Library.load(lib.path)
    assert back.get("wave").model is not None and back.sounds["wave"].filename == "w.wav"

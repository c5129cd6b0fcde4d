"""The gesture vocabulary in the motion library: round trip, no schema bump, corrupt input changes nothing."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from core.demo import DemoPerformer
from core.errors import LibraryError
from core.io.library import SCHEMA_VERSION, Library, Motion
from core.game.vocabulary import STOP_RESPONSE, GestureVocabulary


def _take(seed: int, seconds: float = 1.5):
    clip = DemoPerformer(seed=seed, seconds=seconds, lost_rate=0.0, glitches=False).clip()
    clip.source = f"take-{seed}"
    return clip


def _library(tmp_path) -> Library:
    lib = Library(path=tmp_path / "show.upglib")
    lib.add(Motion(name="bow", recording=_take(9)))
    vocab = lib.gestures
    vocab.add_class("wave", symmetric=True, response="bow")
    vocab.add_class("halt", response=STOP_RESPONSE)
    for k in range(3):
        vocab.add_take("wave", _take(k))
        vocab.add_take("halt", _take(10 + k))
    vocab.null_takes.append(_take(20, seconds=3.0))
    lib.mark_dirty()
    return lib


def _doc(path) -> dict:
    with zipfile.ZipFile(path) as zf:
        return json.loads(zf.read("library.json"))


def _rewrite(path, edit) -> None:
    """Apply ``edit(doc)`` to library.json inside the file (arrays kept)."""
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    doc = json.loads(members["library.json"])
    edit(doc)
    members["library.json"] = json.dumps(doc).encode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    path.write_bytes(buf.getvalue())


def test_vocabulary_round_trips_with_motions_and_keeps_the_schema_version(tmp_path):
    lib = _library(tmp_path)
    path = lib.save()
    doc = _doc(path)
    assert doc["schema_version"] == SCHEMA_VERSION == 1
    assert [c["name"] for c in doc["gestures"]["classes"]] == ["wave", "halt"]
    back = Library.load(path)
    assert back.names() == ["bow"]
    v = back.gestures
    assert v.names() == ["wave", "halt"]
    assert v.get("wave").symmetric and v.get("wave").response == "bow"
    assert v.get("halt").response == STOP_RESPONSE and not v.get("halt").symmetric
    assert len(v.get("wave").takes) == 3 and len(v.null_takes) == 1
    for a, b in zip(lib.gestures.get("wave").takes, v.get("wave").takes):
        assert np.array_equal(a.valid, b.valid) and np.allclose(a.positions[a.valid], b.positions[b.valid])
        assert b.source == a.source
    assert back.to_bytes() == lib.to_bytes()


def test_library_without_gestures_is_written_as_before(tmp_path):
    lib = Library(path=tmp_path / "plain.upglib")
    lib.add(Motion(name="bow", recording=_take(9)))
    path = lib.save()
    assert "gestures" not in _doc(path)
    assert not Library.load(path).gestures


def test_the_saved_vocabulary_trains_a_recogniser(tmp_path):
    lib = _library(tmp_path)
    rec = Library.load(lib.save()).gestures.fit()
    assert set(rec.classes) == {"wave", "halt", "_null"}


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["gestures"]["classes"][0].update(symmetric="yes"), "gesture 'wave': field 'symmetric'"),
    (lambda d: d["gestures"]["classes"][1].update(name="_x"), "reserved for the null class"),
    (lambda d: d["gestures"]["classes"][1].update(name="wave"), "used by two gestures"),
    (lambda d: d["gestures"]["classes"][0].update(response=3), "field 'response'"),
    (lambda d: d["gestures"]["classes"][1].update(response="bow"), "bound to stop"),
    (lambda d: d["gestures"]["classes"][0]["takes"][1].update(frames=2), "gesture 'wave', take 2"),
    (lambda d: d["gestures"]["classes"][0].pop("takes"), "missing field 'takes'"),
    (lambda d: d["gestures"].update(extra=1), "unknown field 'extra'"),
    (lambda d: d["gestures"]["classes"][0]["takes"].pop(), "belongs to no motion"),
    (lambda d: d["gestures"].update(classes={}), "field 'classes' must be a list"),
])
def test_corrupt_vocabulary_gives_a_clear_error_and_changes_nothing(tmp_path, edit, message):
    lib = _library(tmp_path)
    path = lib.save()
    _rewrite(path, edit)
    before = path.read_bytes()
    with pytest.raises(LibraryError, match=message) as info:
        Library.load(path)
    assert str(path) in str(info.value)
    assert path.read_bytes() == before          # a failed load writes nothing


def test_a_corrupt_vocabulary_is_refused_by_the_game_command_and_the_control_room(tmp_path, qtbot):
    # What the user opens it with: the game command exits 2 naming the file, and the control room
    # keeps the library it had (the loader's own refusal is the test above).
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("pytestqt")
    from app.model import AppModel

    lib = _library(tmp_path)
    path = lib.save()
    _rewrite(path, lambda d: d["gestures"]["classes"][0].update(symmetric="yes"))
    before = path.read_bytes()
    repo = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-m", "core", "game", "--library", str(path), "--mode", "command",
                           "--source", "demo://", "--sink", "mujoco"], cwd=repo, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and str(path) in proc.stderr and "field 'symmetric'" in proc.stderr
    model = AppModel("bioloid", preview=False)
    try:
        (tmp_path / "good").mkdir()
        assert model.open_library(_library(tmp_path / "good").save())
        kept = model.library
        assert model.open_library(path) is False
        assert model.library is kept and model.library.gestures.names() == ["wave", "halt"]
        assert any(str(path) in e.message for e in model.errors.entries)
    finally:
        model.shutdown()
    assert path.read_bytes() == before


def test_corrupt_take_array_is_caught_by_its_checksum(tmp_path):
    lib = _library(tmp_path)
    path = lib.save()
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    name = "arrays/g0000/t001.positions.npy"
    blob = bytearray(members[name])
    blob[-5] ^= 0xFF
    members[name] = bytes(blob)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    path.write_bytes(buf.getvalue())
    with pytest.raises(LibraryError, match="t001.positions.npy.*checksum"):
        Library.load(path)


def test_an_unsavable_vocabulary_leaves_the_file_as_it_was(tmp_path):
    lib = _library(tmp_path)
    path = lib.save()
    before = path.read_bytes()
    lib.gestures.classes[0].name = " bad"
    with pytest.raises(LibraryError, match="leading or trailing blanks"):
        lib.save()
    assert path.read_bytes() == before


def test_vocabulary_api_refuses_bad_names():
    v = GestureVocabulary()
    v.add_class("wave")
    with pytest.raises(LibraryError, match="already has"):
        v.add_class("wave")
    with pytest.raises(LibraryError, match="reserved"):
        v.add_class("_null")
    with pytest.raises(LibraryError, match="no gesture 'clap'"):
        v.get("clap")


def test_merging_save_keeps_a_vocabulary_another_program_saved(tmp_path):
    path = Library(path=tmp_path / "show.upglib").save()
    gui = Library.load(path)                     # the GUI holds the file open
    other = Library.load(path)                   # another program teaches a gesture and saves
    other.gestures.add_class("wave")
    other.gestures.add_take("wave", _take(1))
    other.save()
    gui.add(Motion(name="bow", recording=_take(9)))
    gui.save(on_disk_change="merge")
    back = Library.load(path)
    assert back.names() == ["bow"] and back.gestures.names() == ["wave"]
    assert any("gesture vocabulary" in n for n in gui.merge_notes)

"""The Show panel with its own model: timeline, soundtrack set through the panel's model, a show played on the
app's engine (MuJoCo preview off: a recording sink engine) and stopped."""

from __future__ import annotations

import pytest

from core.io.library import Motion
from tests.sound_support import write_tone
from tests.test_playback_engine import wave


@pytest.fixture
def app_model():
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)
    yield model
    model.shutdown()


def test_timeline_soundtrack_and_a_bad_file_changes_nothing(qtbot, app_model, tmp_path):
    from app.show_model import ShowModel
    from app.widgets.show_panel import ShowPanel

    app_model.library.add(Motion.from_model("wave", wave()))
    app_model.library.add(Motion.from_model("bow", wave(goal=30.0)))
    shows = ShowModel(app_model)
    panel = ShowPanel(shows)
    qtbot.addWidget(panel)
    assert shows.define_show("opening", ["wave", "bow"])
    assert panel.picker.itemText(0) == "opening"
    panel.picker.setCurrentText("opening")
    assert [panel.timeline.item(i).text() for i in range(panel.timeline.count())] == \
        ["1. wave  2.0 s  no sound", "2. bow  2.0 s  no sound"]
    assert shows.set_sound("wave", write_tone(tmp_path / "w.ogg", seconds=3.0))
    assert panel.timeline.item(0).text() == "1. wave  3.0 s  sound w.ogg"
    (tmp_path / "bad.flac").write_bytes(b"fLaC" + bytes(100))
    errors = []
    app_model.errorRaised.connect(lambda m, d: errors.append(m))
    assert not shows.set_sound("wave", tmp_path / "bad.flac")
    assert "bad.flac" in errors[-1] and app_model.library.sounds["wave"].filename == "w.ogg"
    assert not shows.play("opening")                  # no engine running: said so, nothing started
    assert "engine is not running" in errors[-1]


def test_a_show_plays_on_the_apps_engine_item_by_item(qtbot, tmp_path):
    from app.model import AppModel
    from app.show_model import ShowModel
    from core.playback.engine import PlaybackEngine
    from tests.test_playback_sinks import RecordingSink

    model = AppModel("bioloid", preview=False)
    engine = PlaybackEngine(model.profile, [RecordingSink("rec", len(model.profile.joints))], realtime=False).start()
    model.host.engine = engine
    try:
        model.library.add(Motion.from_model("wave", wave()))
        model.library.add(Motion.from_model("bow", wave(goal=30.0, name="bow")))
        shows = ShowModel(model)
        shows.define_show("opening", ["wave", "bow"])
        shows.output_spec = f"wav:{tmp_path / 'o.wav'}"
        model.library.set_sound("wave", __import__("core.sound.soundtrack", fromlist=["x"]).Soundtrack.from_file(
            write_tone(tmp_path / "w.wav", seconds=0.5)))
        started = []
        shows.itemStarted.connect(lambda i, n: started.append(n))
        with qtbot.waitSignal(shows.showEnded, timeout=60000) as ended:
            assert shows.play("opening")
        assert ended.args == ["ended"] and started == ["wave", "bow"]
        assert (tmp_path / "o.wav").exists()
        with qtbot.waitSignal(shows.showEnded, timeout=60000) as ended:
            assert shows.play("opening")
            qtbot.waitUntil(lambda: started[-1] == "wave" and len(started) == 3, timeout=30000)
            shows.stop()
        assert ended.args == ["stopped"]
    finally:
        model.host.engine = None
        engine.shutdown()
        model.shutdown()


def test_a_show_is_defined_and_its_sound_sent_to_a_wav_file_from_the_panel(qtbot, app_model, tmp_path, monkeypatch):
    # The panel could play a show but not define one, and offered no WAV file output (the only output
    # of a machine without a sound card).
    from PySide6.QtCore import Qt
    from PySide6.QtWidgets import QDialog, QFileDialog

    from app.show_model import ShowModel
    from app.widgets.show_panel import ShowPanel

    app_model.library.add(Motion.from_model("wave", wave()))
    app_model.library.add(Motion.from_model("bow", wave(goal=30.0)))
    shows = ShowModel(app_model)
    panel = ShowPanel(shows)
    qtbot.addWidget(panel)

    def choose(dialog):
        dialog.name_edit.setText("opening")
        dialog.list.item(1).setCheckState(Qt.Checked)          # bow, then wave: the order of the list
        dialog.list.item(0).setCheckState(Qt.Checked)
        dialog.list.insertItem(0, dialog.list.takeItem(1))     # dragged to the top
        return QDialog.Accepted

    monkeypatch.setattr(panel, "run_dialog", choose)
    panel.new_button.click()
    assert app_model.library.shows["opening"].items[0].motion == "bow"
    assert [i.motion for i in app_model.library.shows["opening"].items] == ["bow", "wave"]
    assert panel.picker.currentText() == "opening" and app_model.library.dirty
    monkeypatch.setattr(QFileDialog, "getSaveFileName", lambda *a, **k: (str(tmp_path / "show_out"), ""))
    panel.output.setCurrentIndex(panel.output.findData("wav-ask"))
    assert shows.output_spec == f"wav:{tmp_path / 'show_out.wav'}"
    assert panel.output.currentText() == f"WAV file: {tmp_path / 'show_out.wav'}"
    monkeypatch.setattr(QFileDialog, "getSaveFileName", lambda *a, **k: ("", ""))     # cancelled: No sound
    panel.output.setCurrentIndex(panel.output.findData("wav-ask"))
    assert shows.output_spec == "none" and panel.output.currentIndex() == 0

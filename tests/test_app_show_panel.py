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

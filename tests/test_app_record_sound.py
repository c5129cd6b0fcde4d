"""The control room records sound with a take: the transport's sound selector, the take's soundtrack."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")
pytest.importorskip("soundfile")

from tests.sound_support import write_tone  # noqa: E402

WAIT_MS = 60000


def test_a_take_recorded_with_sound_gets_it_as_its_soundtrack(qtbot, tmp_path):
    from app.model import AppModel
    from app.widgets.transport import NO_SOUND, TransportBar

    tone = write_tone(tmp_path / "mic.wav", seconds=6.0, samplerate=16000, freq=440.0)
    model = AppModel("bioloid", preview=False)
    try:
        panel = TransportBar(model, lambda: None)
        qtbot.addWidget(panel)
        panel.sound_input.setCurrentText(f"file:{tone}")            # what the operator types
        assert model.recorder.audio_input == f"file:{tone}"
        model.feed.start("demo")
        qtbot.waitUntil(lambda: model.feed.latest() is not None, timeout=WAIT_MS)
        with qtbot.waitSignal(model.recordingChanged, timeout=WAIT_MS):
            qtbot.mouseClick(panel.record_button, pytest.importorskip("PySide6.QtCore").Qt.LeftButton)
        qtbot.waitUntil(lambda: model.feed.recorded_frames() >= 45, timeout=WAIT_MS)
        with qtbot.waitSignal(model.libraryChanged, timeout=WAIT_MS):
            qtbot.mouseClick(panel.record_button, pytest.importorskip("PySide6.QtCore").Qt.LeftButton)
        qtbot.waitUntil(lambda: "take 1" in model.library.sounds, timeout=WAIT_MS)
        take = model.library.get("take 1")
        sound = model.library.sounds["take 1"]
        clip = take.recording
        assert abs(sound.info.duration - (clip.duration + 1.0 / clip.frame_rate)) < 0.02
        x = np.concatenate([b[:, 0] for b in sound.blocks()])
        spec = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
        f = np.fft.rfftfreq(x.size, 1.0 / sound.info.samplerate)
        assert spec[np.abs(f - 440.0) < 20].sum() > 0.5 * spec.sum()      # the input's tone
        panel.sound_input.setCurrentText(NO_SOUND)
        assert model.recorder.audio_input is None
    finally:
        model.feed.stop()
        model.shutdown()


def test_a_sound_input_that_cannot_open_is_said_and_the_take_goes_on(qtbot, tmp_path):
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)
    errors = []
    model.hub.errorRaised.connect(lambda message, detail: errors.append(message))
    try:
        model.recorder.audio_input = f"file:{tmp_path / 'missing.wav'}"
        model.feed.start("demo")
        qtbot.waitUntil(lambda: model.feed.latest() is not None, timeout=WAIT_MS)
        model.start_recording()
        assert model.feed.recording
        qtbot.waitUntil(lambda: bool(errors), timeout=WAIT_MS)
        assert "missing.wav" in errors[0] and "without sound" in errors[0]
        qtbot.waitUntil(lambda: model.feed.recorded_frames() >= 10, timeout=WAIT_MS)
        with qtbot.waitSignal(model.libraryChanged, timeout=WAIT_MS):
            model.stop_recording()
        assert "take 1" in model.library and "take 1" not in model.library.sounds
    finally:
        model.feed.stop()
        model.shutdown()

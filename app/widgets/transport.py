"""Transport: record, train, play once, loop, stop, blend to next, mirror; live sliders.

Amplitude and tempo act on the whole motion; the offset is per joint (a joint
selector and its slider: one slider for all 18 joints twisted the legs). Every
slider has a reset button; the values are remembered (QSettings,
:meth:`TransportBar.remember`) and sent again to a rebuilt engine.
"""

from __future__ import annotations

import time

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QComboBox, QGridLayout, QHBoxLayout, QLabel, QPushButton, QSlider, QToolButton,
                               QVBoxLayout, QWidget)

#: slider name -> (minimum, maximum, default, scale to the engine's unit, unit text)
SLIDERS = {
    "amplitude": (0, 200, 100, 0.01, "x"),
    "tempo": (25, 200, 100, 0.01, "x"),
    "offset": (-30, 30, 0, 1.0, "deg"),
}


#: The sound selector's "record no sound" entry.
NO_SOUND = "no sound"

#: Buttons per row: three fit the bottom-left dock at 1600x1000 (four needed a horizontal scrollbar).
BUTTON_COLUMNS = 3

#: Seconds after a click on Hold before the button follows the engine again: the command is queued,
#: and the engine's state must not undo the click before the engine has had it.
HOLD_SETTLE_S = 1.0


class TransportBar(QWidget):
    """Buttons call the model; sliders act live through ``model.set_modulation``."""

    def __init__(self, model, train_callback, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self._prefs = None
        self.joint_names = list(model.profile.joint_names)
        self.offsets = np.zeros(len(self.joint_names))   # degrees, one per joint
        self.record_button = QPushButton("Record")
        self.record_button.setCheckable(True)
        self.train_button = QPushButton("Train")
        self.play_once_button = QPushButton("Play once")
        self.loop_button = QPushButton("Loop")
        self.stop_button = QPushButton("Stop")
        self.blend_button = QPushButton("Blend to next")
        self.mirror_button = QPushButton("Mirror live")
        # Sustain (issue 11): hold the motion's loop as long as the toggle is on; Finish ends
        # the loop at its phase and plays the outro.
        self.hold_button = QPushButton("Hold")
        self.hold_button.setCheckable(True)
        self.hold_button.setToolTip("hold the motion's loop (it keeps waving) until you release it or press Finish")
        self.finish_button = QPushButton("Finish")
        self.finish_button.setToolTip("leave the loop at its phase and play the outro, then hold the last pose")
        self.section_label = QLabel("section: -")
        self._hold_clicked_at = float("-inf")
        self.buttons = QGridLayout()
        for k, b in enumerate((self.record_button, self.train_button, self.mirror_button, self.play_once_button,
                               self.loop_button, self.blend_button, self.stop_button, self.hold_button,
                               self.finish_button)):
            b.setMinimumHeight(30)
            self.buttons.addWidget(b, k // BUTTON_COLUMNS, k % BUTTON_COLUMNS)
        grid = QGridLayout()
        self.sliders: dict[str, QSlider] = {}
        self.value_labels: dict[str, QLabel] = {}
        self.reset_buttons: dict[str, QToolButton] = {}
        self.offset_joint = QComboBox()
        self.offset_joint.addItems(self.joint_names)
        self.offset_joint.setToolTip("the joint the offset slider moves (each joint keeps its own offset)")
        for row, (name, (lo, hi, default, scale, unit)) in enumerate(SLIDERS.items()):
            s = QSlider(Qt.Horizontal)
            s.setRange(lo, hi)
            s.setValue(default)
            label = QLabel()
            label.setMinimumWidth(self.fontMetrics().horizontalAdvance("-30.00 deg") + 4)
            reset = QToolButton()
            reset.setText("reset")
            reset.setToolTip(f"{name} back to {default * scale:g} {unit}")
            self.sliders[name], self.value_labels[name], self.reset_buttons[name] = s, label, reset
            grid.addWidget(QLabel(name), row, 0)
            grid.addWidget(s, row, 1)
            grid.addWidget(label, row, 2)
            grid.addWidget(reset, row, 3)
            s.valueChanged.connect(lambda v, n=name: self._slid(n, v))
            reset.clicked.connect(lambda _=False, n=name: self.sliders[n].setValue(SLIDERS[n][2]))
            self._show(name, default)
        self.reset_offsets_button = QPushButton("Reset all offsets")
        row = len(SLIDERS)
        # The joint selector spans the slider's row to the right edge, and Reset all offsets sits
        # beside the list of offsets: beside the selector, the two set the Transport's width
        # (a horizontal scrollbar that hid the reset buttons).
        grid.addWidget(QLabel("joint"), row, 0)
        grid.addWidget(self.offset_joint, row, 1, 1, 3)
        self.offsets_label = QLabel()
        self.offsets_label.setWordWrap(True)
        offsets_row = QHBoxLayout()
        offsets_row.addWidget(self.offsets_label, 1)
        offsets_row.addWidget(self.reset_offsets_button, 0, Qt.AlignTop)
        # Sound recorded with each take (the microphone, a file, a phone's WAV stream).
        self.sound_input = QComboBox()
        self.sound_input.setEditable(True)
        self.sound_input.addItems([NO_SOUND, "mic"])
        self.sound_input.setToolTip("record sound with each take: mic, mic:DEVICE, file:PATH or "
                                    "http://PHONE:PORT/audio.wav (it becomes the take's soundtrack)")
        sound_row = QHBoxLayout()
        sound_row.addWidget(QLabel("record sound"))
        sound_row.addWidget(self.sound_input, 1)
        layout = QVBoxLayout(self)
        layout.addLayout(self.buttons)
        layout.addLayout(sound_row)
        layout.addWidget(self.section_label)
        layout.addLayout(grid)
        layout.addLayout(offsets_row)
        layout.addStretch(1)
        self.record_button.toggled.connect(self._record)
        self.sound_input.currentTextChanged.connect(self._sound_chosen)
        self.train_button.clicked.connect(train_callback)
        self.play_once_button.clicked.connect(lambda: model.play_selected(loop=False))
        self.loop_button.clicked.connect(lambda: model.play_selected(loop=True))
        self.stop_button.clicked.connect(model.stop)
        self.blend_button.clicked.connect(model.blend_to_next)
        self.mirror_button.clicked.connect(model.mirror)
        self.hold_button.toggled.connect(self._hold)
        self.finish_button.clicked.connect(self._finish)
        self.offset_joint.currentIndexChanged.connect(self._joint_chosen)
        self.reset_offsets_button.clicked.connect(self.reset_offsets)
        model.recordingChanged.connect(self._recording_changed)
        model.engineChanged.connect(self._resend)
        # One training at a time: the Optimiser's buttons are disabled the same way.
        model.trainingStarted.connect(self._training_started)
        model.trainingEnded.connect(self._training_ended)
        self._show_offsets()

    # --- training (bound methods: a closed panel is disconnected from the model) ----------
    def _training_started(self, _what: str) -> None:
        self.train_button.setEnabled(False)

    def _training_ended(self) -> None:
        self.train_button.setEnabled(True)

    # --- sustain ------------------------------------------------------------------------
    def _hold(self, on: bool) -> None:
        self._hold_clicked_at = time.monotonic()
        if not self._model.hold_loop(on) and on:
            # nothing to hold: the button must not claim a hold (the status bar says why)
            self._show_hold(False)

    def _finish(self) -> None:
        self._hold_clicked_at = time.monotonic()
        self._show_hold(False)
        self._model.finish()

    def _show_hold(self, held: bool) -> None:
        """Set the Hold toggle without sending a command (the engine already is in that state)."""
        if self.hold_button.isChecked() != held:
            self.hold_button.blockSignals(True)
            self.hold_button.setChecked(held)
            self.hold_button.blockSignals(False)

    def refresh(self, frame: int = 0) -> None:
        """From the window's frame timer: the playing section and the hold (3 times a second)."""
        if frame % 10 or not self.isVisible():
            return
        engine = self._model.engine
        st = engine.state if engine is not None else None
        section = getattr(st, "section", None) if st is not None and st.mode == "play" else None
        held = bool(getattr(st, "holding", False)) if st is not None else False
        text = f"section: {section}{' (held)' if held else ''}" if section else f"section: - ({st.mode if st else 'no engine'})"
        lost = getattr(st, "player_lost", "") if st is not None else ""
        if lost:    # mirroring a player the tracker lost: the watchdog holds, then eases the robot to rest
            text += f": {lost}"
        if self.section_label.text() != text:
            self.section_label.setText(text)
            self.section_label.setStyleSheet("color: #c62828; font-weight: bold" if lost else "")
        # The toggle shows the engine's hold (a Loop play, a show), not only the last click.
        if time.monotonic() - self._hold_clicked_at >= HOLD_SETTLE_S:
            self._show_hold(held and st.mode == "play")

    # --- sliders -------------------------------------------------------------------------
    def _show(self, name: str, v: int) -> None:
        lo, hi, default, scale, unit = SLIDERS[name]
        self.value_labels[name].setText(f"{v * scale:.2f} {unit}")

    def _slid(self, name: str, v: int) -> None:
        self._show(name, v)
        value = v * SLIDERS[name][3]
        if name == "offset":
            self.offsets[self.offset_joint.currentIndex()] = value
            self._show_offsets()
            self._model.set_modulation("offset", self.offsets.copy())
        else:
            self._model.set_modulation(name, value)
        self._save()

    def _joint_chosen(self, index: int) -> None:
        s = self.sliders["offset"]
        s.blockSignals(True)
        s.setValue(int(round(self.offsets[index])))
        s.blockSignals(False)
        self._show("offset", s.value())

    def reset_offsets(self) -> None:
        self.offsets[:] = 0.0
        self._joint_chosen(self.offset_joint.currentIndex())
        self._show_offsets()
        self._model.set_modulation("offset", self.offsets.copy())
        self._save()

    def _show_offsets(self) -> None:
        moved = [f"{n} {v:+.0f}" for n, v in zip(self.joint_names, self.offsets) if v != 0.0]
        self.offsets_label.setText("offsets: " + (", ".join(moved) if moved else "none"))

    def _resend(self) -> None:
        """A (re)built engine starts at 1x, 1x, 0 deg: send what the sliders show."""
        if self._model.engine is None:
            return
        for name in ("amplitude", "tempo"):
            if self.sliders[name].value() != SLIDERS[name][2]:
                self._model.set_modulation(name, self.sliders[name].value() * SLIDERS[name][3])
        if np.any(self.offsets):
            self._model.set_modulation("offset", self.offsets.copy())

    # --- remembered values -------------------------------------------------------------------
    def remember(self, prefs) -> None:
        """Restore the slider values from ``prefs`` (QSettings) and keep them there."""
        self._prefs = None
        for name in ("amplitude", "tempo"):
            v = _number(prefs.value(f"transport/{name}"))
            if v is not None:
                lo, hi = SLIDERS[name][:2]
                self.sliders[name].setValue(int(np.clip(round(v), lo, hi)))
        for joint, v in zip(self.joint_names, range(len(self.joint_names))):
            saved = _number(prefs.value(f"transport/offset/{joint}"))
            if saved is not None:
                self.offsets[v] = float(np.clip(saved, SLIDERS["offset"][0], SLIDERS["offset"][1]))
        self._joint_chosen(self.offset_joint.currentIndex())
        self._show_offsets()
        self._prefs = prefs

    def _save(self) -> None:
        if self._prefs is None:
            return
        for name in ("amplitude", "tempo"):
            self._prefs.setValue(f"transport/{name}", self.sliders[name].value())
        for joint, v in zip(self.joint_names, self.offsets):
            self._prefs.setValue(f"transport/offset/{joint}", float(v))

    # --- recording ------------------------------------------------------------------------------
    def _sound_chosen(self, text: str) -> None:
        text = text.strip()
        self._model.recorder.audio_input = None if not text or text == NO_SOUND else text

    def _record(self, on: bool) -> None:
        if on and not self._model.feed.recording:
            self._model.start_recording()
        elif not on and self._model.feed.recording:
            self._model.stop_recording()

    def buttons_size(self):
        """The size the button grid needs (Stop, Hold and Finish included): its dock never gets less."""
        margins = self.layout().contentsMargins()
        hint = self.buttons.sizeHint()
        return hint.width() + margins.left() + margins.right(), hint.height() + margins.top() + margins.bottom()

    def _recording_changed(self, on: bool) -> None:
        self.record_button.blockSignals(True)
        self.record_button.setChecked(on)
        # "Stop rec.": the longer "Stop recording" widened its column and pushed the third one
        # (Mirror live, Blend to next, Finish) off the panel's right edge
        self.record_button.setText("Stop rec." if on else "Record")
        self.record_button.blockSignals(False)


def _number(value) -> float | None:
    """A remembered number, or None when the settings file holds something else (hand-edited, damaged)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if np.isfinite(x) else None

"""Transport: record, train, play once, loop, stop, blend to next, mirror; live sliders."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QGridLayout, QLabel, QPushButton, QSlider, QVBoxLayout, QWidget

#: slider name -> (minimum, maximum, default, scale to the engine's unit, unit text)
SLIDERS = {
    "amplitude": (0, 200, 100, 0.01, "x"),
    "tempo": (25, 200, 100, 0.01, "x"),
    "offset": (-30, 30, 0, 1.0, "deg"),
}


class TransportBar(QWidget):
    """Buttons call the model; sliders act live through ``model.set_modulation``."""

    def __init__(self, model, train_callback, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.record_button = QPushButton("Record")
        self.record_button.setCheckable(True)
        self.train_button = QPushButton("Train")
        self.play_once_button = QPushButton("Play once")
        self.loop_button = QPushButton("Loop")
        self.stop_button = QPushButton("Stop")
        self.blend_button = QPushButton("Blend to next")
        self.mirror_button = QPushButton("Mirror live")
        buttons = QGridLayout()
        for k, b in enumerate((self.record_button, self.train_button, self.mirror_button, self.play_once_button,
                               self.loop_button, self.blend_button, self.stop_button)):
            b.setMinimumHeight(30)
            buttons.addWidget(b, k // 4, k % 4)
        grid = QGridLayout()
        self.sliders: dict[str, QSlider] = {}
        self.value_labels: dict[str, QLabel] = {}
        for row, (name, (lo, hi, default, scale, unit)) in enumerate(SLIDERS.items()):
            s = QSlider(Qt.Horizontal)
            s.setRange(lo, hi)
            s.setValue(default)
            label = QLabel()
            self.sliders[name], self.value_labels[name] = s, label
            grid.addWidget(QLabel(name), row, 0)
            grid.addWidget(s, row, 1)
            grid.addWidget(label, row, 2)
            s.valueChanged.connect(lambda v, n=name: self._slid(n, v))
            self._show(name, default)
        layout = QVBoxLayout(self)
        layout.addLayout(buttons)
        layout.addLayout(grid)
        self.record_button.toggled.connect(self._record)
        self.train_button.clicked.connect(train_callback)
        self.play_once_button.clicked.connect(lambda: model.play_selected(loop=False))
        self.loop_button.clicked.connect(lambda: model.play_selected(loop=True))
        self.stop_button.clicked.connect(model.stop)
        self.blend_button.clicked.connect(model.blend_to_next)
        self.mirror_button.clicked.connect(model.mirror)
        model.recordingChanged.connect(self._recording_changed)

    def _show(self, name: str, v: int) -> None:
        lo, hi, default, scale, unit = SLIDERS[name]
        self.value_labels[name].setText(f"{v * scale:.2f} {unit}")

    def _slid(self, name: str, v: int) -> None:
        self._show(name, v)
        self._model.set_modulation(name, v * SLIDERS[name][3])

    def _record(self, on: bool) -> None:
        if on and not self._model.feed.recording:
            self._model.start_recording()
        elif not on and self._model.feed.recording:
            self._model.stop_recording()

    def _recording_changed(self, on: bool) -> None:
        self.record_button.blockSignals(True)
        self.record_button.setChecked(on)
        self.record_button.setText("Stop recording" if on else "Record")
        self.record_button.blockSignals(False)

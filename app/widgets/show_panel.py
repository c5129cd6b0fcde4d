"""The Show panel: pick a show (or a motion), its timeline, the sound output, play and stop; soundtracks."""

from __future__ import annotations

from PySide6.QtWidgets import (QComboBox, QFileDialog, QHBoxLayout, QLabel, QListWidget, QPushButton, QVBoxLayout,
                               QWidget)


class ShowPanel(QWidget):
    """Widgets only: everything it does goes through :class:`app.show_model.ShowModel`."""

    def __init__(self, show_model, parent: QWidget | None = None):
        super().__init__(parent)
        self.shows = show_model
        self.picker = QComboBox()
        self.output = QComboBox()
        self.timeline = QListWidget()
        self.play_button = QPushButton("Play show")
        self.stop_button = QPushButton("Stop show")
        self.sound_button = QPushButton("Set soundtrack...")
        self.devices_button = QPushButton("Find sound devices")
        self.new_button = QPushButton("New show...")
        self.status = QLabel("")
        self.status.setWordWrap(True)
        row = QHBoxLayout()
        for w in (self.play_button, self.stop_button, self.new_button, self.sound_button, self.devices_button):
            row.addWidget(w)
        layout = QVBoxLayout(self)
        layout.addWidget(QLabel("Show or motion"))
        layout.addWidget(self.picker)
        layout.addWidget(QLabel("Sound output"))
        layout.addWidget(self.output)
        layout.addWidget(self.timeline)
        layout.addLayout(row)
        layout.addWidget(self.status)
        self._fill_outputs([])
        self.refresh()
        show_model.showsChanged.connect(self.refresh)
        show_model.itemStarted.connect(self._item_started)
        show_model.showEnded.connect(lambda why: self.status.setText(f"show {why}"))
        self.picker.currentTextChanged.connect(self._fill_timeline)
        self.output.currentIndexChanged.connect(self._output_picked)
        self.new_button.clicked.connect(self._new_show)
        self.play_button.clicked.connect(self._play)
        self.stop_button.clicked.connect(show_model.stop)
        self.sound_button.clicked.connect(self._choose_sound)
        self.devices_button.clicked.connect(self.find_devices)

    def find_devices(self) -> None:
        """List PortAudio's outputs (on demand: initialising PortAudio probes every sound card, which
        can take long; it must not happen while the window opens and the engine starts)."""
        from core.sound.outputs import list_devices

        devices = list_devices()
        self._fill_outputs(devices)
        self.shows.output_spec = self.output.currentData() or "none"
        self.status.setText(f"{len(devices)} sound output device(s)" if devices else
                            "no sound output device found (a WAV file output needs none)")

    def _fill_outputs(self, devices: list[dict]) -> None:
        self.output.blockSignals(True)
        self.output.clear()
        self.output.addItem("No sound", "none")
        for d in devices:
            self.output.addItem(f"{d['name']} ({d['hostapi']}){' - default' if d['default'] else ''}",
                                f"portaudio:{d['index']}")
        # The show's sound written to a file (core.sound.outputs, wav:FILE): no sound card needed.
        self.output.addItem("WAV file...", "wav-ask")
        self.output.blockSignals(False)

    def _output_picked(self, _index: int) -> None:
        spec = self.output.currentData() or "none"
        if spec == "wav-ask":
            from app.widgets.library_panel import start_dir

            path, _ = QFileDialog.getSaveFileName(self, "Write the show's sound to", start_dir(self.shows.app),
                                                  "WAV files (*.wav)")
            if not path:
                self.output.setCurrentIndex(0)          # back to No sound
                return
            path = path if path.lower().endswith(".wav") else path + ".wav"
            self.output.blockSignals(True)
            self.output.insertItem(self.output.count() - 1, f"WAV file: {path}", f"wav:{path}")
            self.output.setCurrentIndex(self.output.count() - 2)
            self.output.blockSignals(False)
            spec = f"wav:{path}"
        self.shows.output_spec = spec

    def _new_show(self) -> None:
        from PySide6.QtWidgets import QDialog

        from app.widgets.show_dialog import NewShowDialog

        dialog = NewShowDialog(self.shows.library.names(), self)
        if self.run_dialog(dialog) != QDialog.Accepted:
            return
        if self.shows.define_show(dialog.name(), dialog.motions()):
            self.refresh()
            self.picker.setCurrentText(dialog.name())
            self.status.setText(f"show {dialog.name()!r}: {len(dialog.motions())} motion(s) (save the library to keep it)")

    def run_dialog(self, dialog) -> int:
        """Run the dialog modally (tests replace this)."""
        return dialog.exec()

    def refresh(self) -> None:
        current = self.picker.currentText()
        names = self.shows.show_names() + [m for m in self.shows.library.names() if m not in self.shows.library.shows]
        self.picker.blockSignals(True)
        self.picker.clear()
        self.picker.addItems(names)
        if current in names:
            self.picker.setCurrentText(current)
        self.picker.blockSignals(False)
        self._fill_timeline(self.picker.currentText())

    def _fill_timeline(self, name: str) -> None:
        self.timeline.clear()
        if name:
            self.timeline.addItems(self.shows.describe(name))

    def _play(self) -> None:
        name = self.picker.currentText()
        # a refusal is reported by the model (banner, Errors); the line must not keep an old "show ended"
        self.status.setText(f"playing {name}" if self.shows.play(name) else f"{name}: not played (see the error)")

    def _item_started(self, index: int, name: str) -> None:
        self.timeline.setCurrentRow(index)
        self.status.setText(f"item {index + 1}: {name}")

    def _choose_sound(self) -> None:
        name = self.picker.currentText()
        if name not in self.shows.library:
            self.status.setText("pick a motion to give it a soundtrack")
            return
        from app.widgets.library_panel import start_dir

        # the library's folder, else home, like every other dialog (not the folder the app started in)
        path, _ = QFileDialog.getOpenFileName(self, f"Soundtrack for {name}", start_dir(self.shows.app),
                                              "Sound files (*.wav *.flac *.ogg *.mp3)")
        if path and self.shows.set_sound(name, path):
            self.status.setText(f"{name}: soundtrack set (save the library to keep it)")


def add_show_dock(window) -> ShowPanel:
    """Build the Show panel with its own model and dock it in ``window`` (the one line main_window needs)."""
    from PySide6.QtCore import Qt

    from app.show_model import ShowModel

    panel = ShowPanel(ShowModel(window.model, parent=window))
    window._dock("show", "Show", panel, Qt.BottomDockWidgetArea)   # default_layout tabs it with Training
    return panel

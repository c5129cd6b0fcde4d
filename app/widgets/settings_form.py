"""A form built from a settings dataclass: one editor per field, typed by its value, each
labelled with its unit and explained by a tooltip from the dataclass's docstring."""

from __future__ import annotations

import dataclasses
from typing import Any

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QCheckBox, QDoubleSpinBox, QFormLayout, QLabel, QLineEdit, QSpinBox, QWidget

from app.settings_help import settings_help


class SettingsForm(QWidget):
    """Edits a copy of ``settings``; :meth:`value` returns a new dataclass instance.

    Signals
    -------
    changed()
        The user (or :meth:`set_values`) changed a field.
    """

    changed = Signal()

    def __init__(self, settings: Any, parent: QWidget | None = None):
        super().__init__(parent)
        self._cls = type(settings)
        self.editors: dict[str, QWidget] = {}
        self.labels: dict[str, QLabel] = {}
        self._exact: dict[str, float] = {}
        self.help = settings_help(settings)
        layout = QFormLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        for f in dataclasses.fields(settings):
            value = getattr(settings, f.name)
            if isinstance(value, bool):
                ed = QCheckBox()
                ed.toggled.connect(lambda *_: self.changed.emit())
            elif isinstance(value, int):
                ed = QSpinBox()
                ed.setRange(-1_000_000, 10_000_000)
                ed.valueChanged.connect(lambda *_: self.changed.emit())
            elif isinstance(value, float):
                ed = QDoubleSpinBox()
                ed.setDecimals(5)
                ed.setRange(-1e9, 1e9)
                ed.setSingleStep(max(abs(value) / 10.0, 1e-4))
                ed.valueChanged.connect(lambda *_: self.changed.emit())
            else:
                ed = QLineEdit()
                ed.textEdited.connect(lambda *_: self.changed.emit())
            help_ = self.help[f.name]
            label = QLabel(help_.label)
            for w in (ed, label):
                w.setToolTip(help_.tooltip)
            self.editors[f.name], self.labels[f.name] = ed, label
            layout.addRow(label, ed)
            self.set_field(f.name, value)

    def set_field(self, name: str, value: Any) -> None:
        ed = self.editors[name]
        if isinstance(ed, QCheckBox):
            ed.setChecked(value in (True, "true", "True", 1, "1"))
        elif isinstance(ed, QSpinBox):
            ed.setValue(int(value))
        elif isinstance(ed, QDoubleSpinBox):
            ed.setValue(float(value))
            self._exact[name] = float(value)   # the box shows it rounded (e.g. 1/15)
        else:
            ed.setText(str(value))

    def set_values(self, settings: Any) -> None:
        """Show every field of ``settings`` (a dataclass of this form's type)."""
        for f in dataclasses.fields(settings):
            self.set_field(f.name, getattr(settings, f.name))

    def value(self) -> Any:
        kwargs = {}
        for name, ed in self.editors.items():
            if isinstance(ed, QCheckBox):
                kwargs[name] = ed.isChecked()
            elif isinstance(ed, QDoubleSpinBox):
                # What the box shows is the value rounded to its decimals: an untouched field
                # gives back the exact value it was set to, not the rounding.
                exact = self._exact.get(name)
                shown = ed.value()
                near = exact is not None and abs(shown - exact) <= 0.5 * 10.0 ** -ed.decimals() + 1e-15
                kwargs[name] = exact if near else shown
            elif isinstance(ed, QSpinBox):
                kwargs[name] = ed.value()
            else:
                kwargs[name] = ed.text()
        return self._cls(**kwargs)

"""A form built from a settings dataclass (one editor per field, typed by the default)."""

from __future__ import annotations

import dataclasses
from typing import Any

from PySide6.QtWidgets import QCheckBox, QDoubleSpinBox, QFormLayout, QLineEdit, QSpinBox, QWidget


class SettingsForm(QWidget):
    """Edits a copy of ``settings``; :meth:`value` returns a new dataclass instance."""

    def __init__(self, settings: Any, parent: QWidget | None = None):
        super().__init__(parent)
        self._cls = type(settings)
        self.editors: dict[str, QWidget] = {}
        layout = QFormLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        for f in dataclasses.fields(settings):
            value = getattr(settings, f.name)
            if isinstance(value, bool):
                ed = QCheckBox()
                ed.setChecked(value)
            elif isinstance(value, int):
                ed = QSpinBox()
                ed.setRange(-1_000_000, 10_000_000)
                ed.setValue(value)
            elif isinstance(value, float):
                ed = QDoubleSpinBox()
                ed.setDecimals(5)
                ed.setRange(-1e9, 1e9)
                ed.setSingleStep(max(abs(value) / 10.0, 1e-4))
                ed.setValue(value)
            else:
                ed = QLineEdit(str(value))
            ed.setToolTip(f"{f.name} (default {f.default if f.default is not dataclasses.MISSING else '?'})")
            self.editors[f.name] = ed
            layout.addRow(f.name, ed)

    def set_field(self, name: str, value: Any) -> None:
        ed = self.editors[name]
        if isinstance(ed, QCheckBox):
            ed.setChecked(bool(value))
        elif isinstance(ed, (QSpinBox, QDoubleSpinBox)):
            ed.setValue(value)
        else:
            ed.setText(str(value))

    def value(self) -> Any:
        kwargs = {}
        for name, ed in self.editors.items():
            if isinstance(ed, QCheckBox):
                kwargs[name] = ed.isChecked()
            elif isinstance(ed, (QSpinBox, QDoubleSpinBox)):
                kwargs[name] = ed.value()
            else:
                kwargs[name] = ed.text()
        return self._cls(**kwargs)

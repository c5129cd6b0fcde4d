"""Optimiser selector with each learner's settings, presets, Train, and a Table-1 comparison run.

The fast learner comes first and is the default (milliseconds, the most
accurate here). The chosen learner and every field a user edited are
remembered (QSettings, :meth:`OptimiserPanel.remember`).
"""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QComboBox, QHBoxLayout, QHeaderView, QLabel, QListWidget, QListWidgetItem, QPushButton,
                               QScrollArea, QSizePolicy, QSpinBox, QStackedWidget, QTableWidget, QTableWidgetItem,
                               QVBoxLayout, QWidget)

from app.learner_presets import PRESETS, apply_preset
from app.widgets.settings_form import SettingsForm

#: Human names of the registered learners (the paper's methods).
LEARNER_TITLES = {"fast": "fast (least squares)", "enac": "natural gradient (eNAC)", "pso": "PSO",
                  "ica": "ICA (imperialist)", "abc": "ABC (bee colony)", "cmaes": "CMA-ES"}
#: The comparison table's headers: the numbers' in two short lines, so the learners' full names fit beside
#: them in the left dock (one-line headers left the names "fast ..." and cut the time column).
TABLE_COLUMNS = ("method", "conv.\n%", "mean\n%", "median\n%", "time\ns")
COLUMN_TIPS = ("the learner", "convergence: joints with an error (NRMSE) of at most 5 %", "mean error (NRMSE) %",
               "median error (NRMSE) %", "training time, seconds")


class OptimiserPanel(QWidget):
    """One settings form per learner (edits persist while switching); the model trains."""

    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        from core.optim.base import default_settings, learners

        self._model = model
        # The fast learner first: the default (issue 16: the form used to open on ABC).
        self.names = sorted(learners(), key=lambda n: (n != "fast", n != "enac", n))
        self._prefs = None
        self.method_combo = QComboBox()
        self.forms: dict[str, SettingsForm] = {}
        self.stack = QStackedWidget()
        for name in self.names:
            self.method_combo.addItem(LEARNER_TITLES.get(name, name), name)
            form = SettingsForm(default_settings(name))
            form.changed.connect(lambda n=name: self._store(n))
            self.forms[name] = form
            self.stack.addWidget(form)
        self.preset_buttons: dict[str, QPushButton] = {}
        presets = QHBoxLayout()
        presets.addWidget(QLabel("Preset:"))
        for preset in PRESETS:
            b = QPushButton(preset)
            b.setToolTip({"quick": "a first look: smaller budgets and searches",
                          "accurate": "larger budgets and finer searches, for the motion you keep",
                          "paper": "the seed paper's integration step (1 ms); about 10x slower"}[preset])
            b.clicked.connect(lambda _=False, p=preset: self.apply_preset(p))
            self.preset_buttons[preset] = b
        defaults = QPushButton("defaults")
        defaults.setToolTip("the learner's default settings")
        defaults.clicked.connect(lambda: self.apply_preset(None))
        self.preset_buttons["defaults"] = defaults
        for b in self.preset_buttons.values():
            presets.addWidget(_compact(b))
        presets.addStretch(1)
        scroll = QScrollArea()
        scroll.setWidget(self.stack)
        scroll.setWidgetResizable(True)
        scroll.setMinimumHeight(160)
        self.seed_spin = QSpinBox()
        self.seed_spin.setRange(0, 2**31 - 1)
        self.seed_spin.setToolTip("the random seed of training and comparison runs (same seed, same result)")
        self.train_button = QPushButton("Train selected motion")
        self.compare_list = QListWidget()
        for name in self.names:
            item = QListWidgetItem(LEARNER_TITLES.get(name, name))
            item.setData(Qt.UserRole, name)
            item.setFlags(item.flags() | Qt.ItemIsUserCheckable)
            item.setCheckState(Qt.Checked if name in ("fast", "enac") else Qt.Unchecked)
            self.compare_list.addItem(item)
        self.compare_list.setMaximumHeight(90)
        self.compare_button = QPushButton("Compare checked methods")
        self.table = QTableWidget(0, len(TABLE_COLUMNS))
        self.table.setHorizontalHeaderLabels(TABLE_COLUMNS)
        for c, tip in enumerate(COLUMN_TIPS):
            self.table.horizontalHeaderItem(c).setToolTip(tip)
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QTableWidget.NoEditTriggers)
        # Sized to its content: the header and one row per learner.
        self.table.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 6)
        self.table.setMinimumHeight(self.table.horizontalHeader().sizeHint().height()
                                    + len(self.names) * self.table.verticalHeader().defaultSectionSize() + 4)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeToContents)
        self.table.horizontalHeader().setSectionResizeMode(0, QHeaderView.Stretch)
        row = QHBoxLayout()
        row.addWidget(QLabel("Method:"))
        row.addWidget(self.method_combo, 1)
        # The seed beside Train (the method row with it was wider than the dock: the seed was cut).
        train_row = QHBoxLayout()
        train_row.addWidget(self.train_button, 1)
        train_row.addWidget(QLabel("seed"))
        train_row.addWidget(self.seed_spin)
        compare_label = QLabel("Comparison (same motion, each method's settings above):")
        compare_label.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.addLayout(row)
        layout.addLayout(presets)
        layout.addWidget(scroll, 2)
        layout.addLayout(train_row)
        layout.addWidget(compare_label)
        layout.addWidget(self.compare_list)
        layout.addWidget(self.compare_button)
        layout.addWidget(self.table, 1)
        self.method_combo.currentIndexChanged.connect(self._method_changed)
        self.train_button.clicked.connect(self.train)
        self.compare_button.clicked.connect(self.compare)
        model.comparisonRow.connect(self._add_row)
        model.trainingStarted.connect(lambda _: self._busy(True))
        model.trainingEnded.connect(lambda: self._busy(False))

    # --- remembered choices ------------------------------------------------------------
    def remember(self, prefs) -> None:
        """Restore the learner and edited fields from ``prefs`` (QSettings) and keep them there."""
        self._prefs = None   # no writes while restoring
        for name, form in self.forms.items():
            prefs.beginGroup(f"learner/{name}")
            for key in prefs.childKeys():
                if key in form.editors:
                    try:
                        form.set_field(key, prefs.value(key))
                    except (TypeError, ValueError):
                        pass   # a value from an older version that no longer fits: keep the default
            prefs.endGroup()
        method = prefs.value("learner/method")
        if method in self.names:
            self.set_method(str(method))
        self._prefs = prefs

    def _store(self, name: str) -> None:
        if self._prefs is None:
            return
        values = self.forms[name].value()
        for key in self.forms[name].editors:
            self._prefs.setValue(f"learner/{name}/{key}", getattr(values, key))

    def _method_changed(self, index: int) -> None:
        self.stack.setCurrentIndex(index)
        if self._prefs is not None:
            self._prefs.setValue("learner/method", self.current_method())

    def apply_preset(self, preset: str | None) -> None:
        """Show ``preset``'s settings (None: the defaults) in the current learner's form."""
        from core.optim.base import default_settings

        name = self.current_method()
        try:
            settings = default_settings(name) if preset is None else apply_preset(preset, name)
        except ValueError as exc:
            self._model.report_error(f"preset {preset}: {exc}")
            return
        self.forms[name].set_values(settings)
        self._store(name)

    def current_method(self) -> str:
        return self.method_combo.currentData()

    def set_method(self, name: str) -> None:
        self.method_combo.setCurrentIndex(self.names.index(name))

    def settings_for(self, name: str):
        return self.forms[name].value()

    def checked_methods(self) -> list[str]:
        out = []
        for i in range(self.compare_list.count()):
            item = self.compare_list.item(i)
            if item.checkState() == Qt.Checked:
                out.append(item.data(Qt.UserRole))
        return out

    def set_checked(self, names: list[str]) -> None:
        for i in range(self.compare_list.count()):
            item = self.compare_list.item(i)
            item.setCheckState(Qt.Checked if item.data(Qt.UserRole) in names else Qt.Unchecked)

    def _busy(self, busy: bool) -> None:
        self.train_button.setEnabled(not busy)
        self.compare_button.setEnabled(not busy)

    def train(self) -> None:
        name = self.current_method()
        try:
            settings = self.settings_for(name)
        except Exception as exc:
            self._model.report_error(f"{name} settings: {exc}", repr(exc))
            return
        self._model.train(name, settings, seed=self.seed_spin.value())

    def compare(self) -> None:
        names = self.checked_methods()
        if not names:
            self._model.report_error("compare: check at least one method")
            return
        settings = {}
        for name in names:
            try:
                settings[name] = self.settings_for(name)
            except Exception as exc:   # a bad field: said like train says it, not a traceback
                self._model.report_error(f"compare: {name} settings: {exc}", repr(exc))
                return
        self.table.setRowCount(0)
        self._model.compare(settings, seed=self.seed_spin.value())

    def _add_row(self, row) -> None:
        r = self.table.rowCount()
        self.table.insertRow(r)
        values = (LEARNER_TITLES.get(row.optimizer, row.optimizer), f"{row.convergence_pct:.1f}",
                  f"{row.mean_nrmse:.2f}", f"{row.median_nrmse:.2f}", f"{row.seconds:.2f}")
        for c, text in enumerate(values):
            self.table.setItem(r, c, QTableWidgetItem(text))


def _compact(button: QPushButton) -> QPushButton:
    """A button as narrow as its text: the style's 80 px minimum per button clipped the preset row."""
    button.setMinimumWidth(button.fontMetrics().horizontalAdvance(button.text()) + 16)
    button.setSizePolicy(QSizePolicy.Preferred, button.sizePolicy().verticalPolicy())
    return button

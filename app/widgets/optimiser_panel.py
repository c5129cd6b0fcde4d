"""Optimiser selector with each learner's settings, Train, and a Table-1 comparison run."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QComboBox, QHBoxLayout, QLabel, QListWidget, QListWidgetItem, QPushButton,
                               QScrollArea, QSpinBox, QStackedWidget, QTableWidget, QTableWidgetItem,
                               QVBoxLayout, QWidget)

from app.widgets.settings_form import SettingsForm

#: Human names of the registered learners (the paper's methods).
LEARNER_TITLES = {"fast": "fast (least squares)", "enac": "natural gradient (eNAC)", "pso": "PSO",
                  "ica": "ICA (imperialist)", "abc": "ABC (bee colony)", "cmaes": "CMA-ES"}
TABLE_COLUMNS = ("method", "convergence %", "mean error %", "median %", "time s")


class OptimiserPanel(QWidget):
    """One settings form per learner (edits persist while switching); the model trains."""

    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        from core.optim.base import default_settings, learners

        self._model = model
        self.names = list(learners())
        self.method_combo = QComboBox()
        self.forms: dict[str, SettingsForm] = {}
        self.stack = QStackedWidget()
        for name in self.names:
            self.method_combo.addItem(LEARNER_TITLES.get(name, name), name)
            form = SettingsForm(default_settings(name))
            self.forms[name] = form
            self.stack.addWidget(form)
        scroll = QScrollArea()
        scroll.setWidget(self.stack)
        scroll.setWidgetResizable(True)
        scroll.setMinimumHeight(60)
        self.seed_spin = QSpinBox()
        self.seed_spin.setRange(0, 2**31 - 1)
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
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QTableWidget.NoEditTriggers)
        self.table.setMinimumHeight(60)
        row = QHBoxLayout()
        row.addWidget(QLabel("Method:"))
        row.addWidget(self.method_combo, 1)
        row.addWidget(QLabel("seed"))
        row.addWidget(self.seed_spin)
        layout = QVBoxLayout(self)
        layout.addLayout(row)
        layout.addWidget(scroll, 2)
        layout.addWidget(self.train_button)
        layout.addWidget(QLabel("Comparison (same motion, each method's settings above):"))
        layout.addWidget(self.compare_list)
        layout.addWidget(self.compare_button)
        layout.addWidget(self.table, 1)
        self.method_combo.currentIndexChanged.connect(lambda i: self.stack.setCurrentIndex(i))
        self.train_button.clicked.connect(self.train)
        self.compare_button.clicked.connect(self.compare)
        model.comparisonRow.connect(self._add_row)
        model.trainingStarted.connect(lambda _: self._busy(True))
        model.trainingEnded.connect(lambda: self._busy(False))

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
        self.table.setRowCount(0)
        self._model.compare({n: self.settings_for(n) for n in names}, seed=self.seed_spin.value())

    def _add_row(self, row) -> None:
        r = self.table.rowCount()
        self.table.insertRow(r)
        values = (LEARNER_TITLES.get(row.optimizer, row.optimizer), f"{row.convergence_pct:.1f}",
                  f"{row.mean_nrmse:.2f}", f"{row.median_nrmse:.2f}", f"{row.seconds:.2f}")
        for c, text in enumerate(values):
            self.table.setItem(r, c, QTableWidgetItem(text))

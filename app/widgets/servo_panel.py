"""Servo status: one row per servo (position, load, temperature, voltage, torque, alarms),
colour-coded; port selector (serial ports + the emulator) and connect/disconnect."""

from __future__ import annotations

from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (QComboBox, QHBoxLayout, QLabel, QPushButton, QTableWidget, QTableWidgetItem,
                               QVBoxLayout, QWidget)

from app.engine_host import EMULATOR_PORT

COLUMNS = ("id", "joint", "pos deg", "load %", "temp C", "volt V", "torque", "alarm")
OK, WARN, BAD, UNKNOWN = QColor("#c8e6c9"), QColor("#fff9c4"), QColor("#ffcdd2"), QColor("#eeeeee")
#: Thresholds for the colours (AX-12A: shuts down at 70 C by default, 9-12 V supply).
TEMP_WARN_C, TEMP_BAD_C = 55.0, 70.0
VOLT_LOW_V, VOLT_HIGH_V = 9.0, 12.6
LOAD_WARN = 0.7


def _fmt(v, scale: float = 1.0, digits: int = 1) -> str:
    return "-" if v is None else f"{v * scale:.{digits}f}"


class ServoPanel(QWidget):
    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.port_combo = QComboBox()
        self.port_combo.setEditable(True)
        self.refresh_ports_button = QPushButton("Rescan")
        self.connect_button = QPushButton("Connect")
        self.disconnect_button = QPushButton("Disconnect")
        self.state_label = QLabel()
        profile = model.profile
        self.table = QTableWidget(len(profile.joints), len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QTableWidget.NoEditTriggers)
        for r, spec in enumerate(profile.joints):
            for c in range(len(COLUMNS)):
                self.table.setItem(r, c, QTableWidgetItem(""))
            self.table.item(r, 0).setText(str(spec.servo_id))
            self.table.item(r, 1).setText(spec.name)
        # Sized to its content: compact rows (all 18 fit under the preview at 1600x1000) and
        # columns as wide as their longest value, so the dock's width shows every column.
        self.table.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 6)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.setHorizontalScrollBarPolicy(Qt.ScrollBarAsNeeded)
        samples = ("18", max((s.name for s in profile.joints), key=len), "-150.0", "-100", "100", "12.6", "off",
                   "overload")
        self._columns_width = 0
        for c, sample in enumerate(samples):
            header = self.table.horizontalHeader().fontMetrics().horizontalAdvance(COLUMNS[c])
            width = max(self.fontMetrics().horizontalAdvance(sample), header) + 16
            self.table.setColumnWidth(c, width)
            self._columns_width += width
        self._shown: dict[tuple[int, int], tuple[str, int]] = {}  # (row, column) -> (text, colour) on screen
        row = QHBoxLayout()
        row.addWidget(QLabel("Port:"))
        row.addWidget(self.port_combo, 1)
        row.addWidget(self.refresh_ports_button)
        row.addWidget(self.connect_button)
        row.addWidget(self.disconnect_button)
        layout = QVBoxLayout(self)
        layout.addLayout(row)
        layout.addWidget(self.state_label)
        layout.addWidget(self.table, 1)
        self.rescan()
        self.refresh_ports_button.clicked.connect(self.rescan)
        self.connect_button.clicked.connect(lambda: model.connect_servos(self.port_combo.currentText().strip()))
        self.disconnect_button.clicked.connect(model.disconnect_servos)
        model.engineChanged.connect(self.refresh)
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.refresh)
        self._timer.start(200)  # 5 Hz: status is read on the bus one servo per tick anyway

    def preferred_width(self) -> int:
        """Width that shows every column (the dock is sized to it by the default layout)."""
        return self._columns_width + self.table.verticalScrollBar().sizeHint().width() + 2 * self.table.frameWidth() + 24

    def content_height(self) -> int:
        """Height of the header and every row."""
        rows = sum(self.table.rowHeight(r) for r in range(self.table.rowCount()))
        return rows + self.table.horizontalHeader().height() + 2 * self.table.frameWidth()

    def rescan(self) -> None:
        from core.io.dynamixel.ports import list_serial_ports

        current = self.port_combo.currentText()
        self.port_combo.clear()
        self.port_combo.addItem(EMULATOR_PORT)
        try:
            for p in list_serial_ports():
                self.port_combo.addItem(p.device)
        except Exception as exc:
            self._model.report_error(f"listing serial ports: {exc}")
        if current:
            self.port_combo.setCurrentText(current)

    def set_port(self, port: str) -> None:
        self.port_combo.setCurrentText(port)

    def servo_rows(self) -> dict[int, dict]:
        """servo id -> the latest reading (the sink's JSON), empty when not connected."""
        engine = self._model.engine
        if engine is None:
            return {}
        for name, status in engine.state.sinks:
            if status is not None and "servos" in status.detail:
                return {int(k): v for k, v in status.detail["servos"].items()}
        return {}

    def bus_torque_on(self) -> bool | None:
        """What the servo sink last commanded (torque off is a broadcast; the rows are read one by one)."""
        engine = self._model.engine
        if engine is None:
            return None
        for name, status in engine.state.sinks:
            if status is not None and "servos" in status.detail:
                return bool(status.torque_on)
        return None

    def refresh(self) -> None:
        if not self.isVisible():   # a closed or tabbed-away panel costs nothing
            return
        m = self._model
        port = m.host.port if m.engine is not None else None
        if m.connecting:
            self.state_label.setText(f"connecting to {m.port_wanted}...")
        elif port:
            device = m.host.emulator.device_path if port == EMULATOR_PORT and m.host.emulator else port
            torque = self.bus_torque_on()
            torque_text = ("" if torque is None else " &nbsp; torque <b>on</b>" if torque
                           else " &nbsp; <b style='color:#c62828'>torque OFF</b> (still reading status)")
            self.state_label.setText(f"<b style='color:#2e7d32'>connected</b>: {port} ({device}){torque_text}")
        else:
            self.state_label.setText("<b>not connected</b> (preview only)")
        self.connect_button.setEnabled(not m.connecting)
        self.disconnect_button.setEnabled(bool(port) and not m.connecting)
        rows = self.servo_rows()
        for r, spec in enumerate(m.profile.joints):
            s = rows.get(spec.servo_id)
            self._fill(r, s)

    def _set(self, r: int, c: int, text: str, colour: QColor) -> None:
        # Only touch a cell that changed. Qt ignores an equal value itself, but 216 calls through
        # the bindings 5 times a second are still GUI-thread time (refresh: ~1.1 -> ~0.8 ms).
        key = (text, colour.rgb())
        if self._shown.get((r, c)) == key:
            return
        self._shown[(r, c)] = key
        item = self.table.item(r, c)
        item.setText(text)
        item.setBackground(colour)

    def _fill(self, r: int, s: dict | None) -> None:
        if s is None or not s.get("answered"):
            texts = ["-"] * 6 if s is None else ["-"] * 5 + [", ".join(s.get("alarms", [])) or "no answer"]
            for c, text in enumerate(texts, start=2):
                self._set(r, c, text, UNKNOWN if s is None else BAD)
            return
        load, temp, volt, torque = s.get("load"), s.get("temperature_c"), s.get("voltage_v"), s.get("torque_on")
        alarms = s.get("alarms") or []
        self._set(r, 2, _fmt(s.get("position_deg")), OK)
        self._set(r, 3, _fmt(load, 100.0, 0), UNKNOWN if load is None else WARN if abs(load) >= LOAD_WARN else OK)
        self._set(r, 4, _fmt(temp, digits=0), UNKNOWN if temp is None else BAD if temp >= TEMP_BAD_C else
                  WARN if temp >= TEMP_WARN_C else OK)
        self._set(r, 5, _fmt(volt), UNKNOWN if volt is None else OK if VOLT_LOW_V <= volt <= VOLT_HIGH_V else BAD)
        self._set(r, 6, "on" if torque else "off", OK if torque else WARN)
        self._set(r, 7, ", ".join(alarms) or "ok", BAD if alarms else OK)

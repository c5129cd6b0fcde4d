"""The emergency-stop control: large, always visible, latched until re-armed."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QWidget


class EmergencyStopBar(QWidget):
    """A red STOP button, the latch state and why the system stopped, and Re-arm.

    The widget owns no state: it calls ``model.emergency_stop`` / ``model.rearm``
    and shows ``model.estop_latched`` / ``model.estop_reason`` when the model
    signals ``safetyChanged``. It stays usable while a dialog is open
    (:class:`app.estop_guard.EStopGuard`).
    """

    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.setObjectName("EmergencyStopBar")
        self.stop_button = QPushButton("EMERGENCY STOP\n(Esc / Space)")
        self.stop_button.setObjectName("estopButton")
        self.stop_button.setMinimumSize(220, 64)
        self.stop_button.setFocusPolicy(Qt.NoFocus)  # never steal focus from what the operator types
        self.stop_button.setStyleSheet(
            "QPushButton#estopButton { background: #c62828; color: white; font-size: 18px;"
            " font-weight: bold; border: 3px solid #7f0000; border-radius: 8px; }"
            "QPushButton#estopButton:pressed { background: #7f0000; }")
        self.state_label = QLabel()
        self.state_label.setWordWrap(True)
        self.state_label.setMinimumWidth(260)
        self.rearm_button = QPushButton("Re-arm")
        self.rearm_button.setFocusPolicy(Qt.NoFocus)
        self.rearm_button.setMinimumHeight(40)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(6, 4, 6, 4)
        layout.addWidget(self.stop_button)
        layout.addWidget(self.state_label, 1)
        layout.addWidget(self.rearm_button)
        # On press, not on release: a hand that slides off the button before letting go still stops.
        self.stop_button.pressed.connect(lambda: self.stop("operator pressed the STOP button"))
        self.rearm_button.clicked.connect(self._model.rearm)
        self._model.safetyChanged.connect(self.refresh)
        self.refresh()

    def stop(self, reason: str) -> None:
        """Latch the emergency stop (the keys, the button and the e-stop guard all come here)."""
        self._model.emergency_stop(reason)

    def refresh(self) -> None:
        latched = self._model.estop_latched
        if latched:
            self.state_label.setText(f"<b style='color:#c62828'>STOPPED</b>: {self._model.estop_reason}"
                                     "<br>Nothing moves until you re-arm.")
            self.setStyleSheet("QWidget#EmergencyStopBar { background: #ffebee; }")
        else:
            self.state_label.setText("<b style='color:#2e7d32'>ARMED</b>: motion allowed.")
            self.setStyleSheet("")
        self.rearm_button.setEnabled(latched)

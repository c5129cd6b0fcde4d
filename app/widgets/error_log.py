"""The error panel: every error any worker, command or source raised, newest last."""

from __future__ import annotations

import time

from PySide6.QtWidgets import QHBoxLayout, QListWidget, QListWidgetItem, QPlainTextEdit, QPushButton, QVBoxLayout, QWidget


class ErrorLogPanel(QWidget):
    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        self.list = QListWidget()
        self.detail = QPlainTextEdit()
        self.detail.setReadOnly(True)
        self.detail.setMaximumHeight(120)
        self.clear_button = QPushButton("Clear")
        layout = QVBoxLayout(self)
        layout.addWidget(self.list, 1)
        layout.addWidget(self.detail)
        row = QHBoxLayout()
        row.addStretch(1)
        row.addWidget(self.clear_button)
        layout.addLayout(row)
        self.clear_button.clicked.connect(self._clear)
        self.list.currentItemChanged.connect(lambda item, _: self.detail.setPlainText(
            item.data(256) if item is not None else ""))
        model.errorRaised.connect(self.add)

    def add(self, message: str, detail: str) -> None:
        item = QListWidgetItem(f"{time.strftime('%H:%M:%S')}  {message}")
        item.setData(256, detail or message)
        self.list.addItem(item)
        self.list.scrollToBottom()

    def _clear(self) -> None:
        self.list.clear()
        self.detail.clear()

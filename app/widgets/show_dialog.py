"""The New show dialog: a name and the library's motions in the order they play."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QAbstractItemView, QDialog, QDialogButtonBox, QLabel, QLineEdit, QListWidget,
                               QListWidgetItem, QVBoxLayout, QWidget)


class NewShowDialog(QDialog):
    """Tick the motions of a show; drag them into the order they play.

    ``name()`` and ``motions()`` give the choice (the show model checks it: a name, at least one motion).
    """

    def __init__(self, motion_names: list[str], parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle("New show")
        self.name_edit = QLineEdit()
        self.name_edit.setPlaceholderText("show name")
        self.list = QListWidget()
        self.list.setDragDropMode(QAbstractItemView.InternalMove)     # the order the items play in
        for m in motion_names:
            item = QListWidgetItem(m)
            item.setFlags(item.flags() | Qt.ItemIsUserCheckable)
            item.setCheckState(Qt.Unchecked)
            self.list.addItem(item)
        buttons = QDialogButtonBox(QDialogButtonBox.Ok | QDialogButtonBox.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addWidget(QLabel("Name"))
        layout.addWidget(self.name_edit)
        layout.addWidget(QLabel("Motions (ticked ones play, top to bottom; drag to reorder)"))
        layout.addWidget(self.list)
        layout.addWidget(buttons)

    def name(self) -> str:
        return self.name_edit.text().strip()

    def motions(self) -> list[str]:
        return [self.list.item(i).text() for i in range(self.list.count())
                if self.list.item(i).checkState() == Qt.Checked]


__all__ = ["NewShowDialog"]

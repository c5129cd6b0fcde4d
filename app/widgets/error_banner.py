"""A banner under the e-stop bar for errors that need the user's attention.

Not a dialog: nothing waits for it, so the e-stop bar, the keys and every
panel keep working while it is shown. It shows the latest error (and how many
more arrived since it was dismissed); *Details* raises the Errors panel,
*Dismiss* hides it until the next error.
"""

from __future__ import annotations

from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QSizePolicy, QWidget


class ErrorBanner(QWidget):
    """Parameters: ``model`` (its ``errorRaised`` signal) and ``show_details`` (raises the Errors panel)."""

    def __init__(self, model, show_details, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("ErrorBanner")
        self.setStyleSheet("QWidget#ErrorBanner { background: #fff3e0; border-bottom: 2px solid #ef6c00; }")
        self.message_label = QLabel()
        self.message_label.setWordWrap(True)
        self.message_label.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Preferred)   # never widens the window
        self.details_button = QPushButton("Details")
        self.dismiss_button = QPushButton("Dismiss")
        layout = QHBoxLayout(self)
        layout.setContentsMargins(8, 2, 8, 2)
        layout.addWidget(QLabel("<b style='color:#e65100'>&#9888;</b>"))
        layout.addWidget(self.message_label, 1)
        layout.addWidget(self.details_button)
        layout.addWidget(self.dismiss_button)
        self.unseen = 0
        self.details_button.clicked.connect(show_details)
        self.dismiss_button.clicked.connect(self.dismiss)
        model.errorRaised.connect(self.show_error)
        self.hide()

    def show_error(self, message: str, detail: str = "") -> None:
        self.unseen += 1
        more = f" <i>(+{self.unseen - 1} more, see Details)</i>" if self.unseen > 1 else ""
        self.message_label.setText(f"<b>Error:</b> {_escape(message)}{more}")
        self.setToolTip(detail or message)
        self.show()

    def dismiss(self) -> None:
        self.unseen = 0
        self.hide()


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")

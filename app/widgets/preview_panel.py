"""MuJoCo preview panel: the robot as commanded, rendered offscreen by the host's render thread."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QRect, Qt, QTimer
from PySide6.QtGui import QImage, QPainter
from PySide6.QtWidgets import QLabel, QSizePolicy, QVBoxLayout, QWidget


def frame_to_qimage(frame: np.ndarray) -> QImage:
    """RGB uint8 (H, W, 3) -> QImage (a copy, so the array may change afterwards)."""
    frame = np.ascontiguousarray(frame)
    h, w, _ = frame.shape
    return QImage(frame.data, w, h, 3 * w, QImage.Format_RGB888).copy()


class FrameView(QWidget):
    """Paints the latest frame, scaled to fit, or a line of text.

    Why not a QLabel with a pixmap: every ``setPixmap`` asks the layout for a new
    geometry, which relaid and repainted the whole main window (every plot, table
    and dock) on each preview frame: measured, 7 full-window repaints a second
    and most of the GUI thread's time. This widget only repaints itself.
    """

    def __init__(self, text: str = "", parent: QWidget | None = None):
        super().__init__(parent)
        self._image: QImage | None = None
        self._text = text
        self.setMinimumSize(240, 180)
        self.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Expanding)
        self.setAttribute(Qt.WA_OpaquePaintEvent)      # the whole rectangle is painted below

    def set_image(self, image: QImage) -> None:
        self._image, self._text = image, ""
        self.update()

    def set_text(self, text: str) -> None:
        if text != self._text or self._image is not None:
            self._image, self._text = None, text
            self.update()

    def image(self) -> QImage | None:
        """The frame shown now (None while a text is shown)."""
        return self._image

    def text(self) -> str:
        return self._text

    def paintEvent(self, event) -> None:  # noqa: N802 (Qt's name)
        painter = QPainter(self)
        painter.fillRect(self.rect(), self.palette().window())
        if self._image is not None and not self._image.isNull():
            size = self._image.size().scaled(self.size(), Qt.KeepAspectRatio)
            x, y = (self.width() - size.width()) // 2, (self.height() - size.height()) // 2
            painter.setRenderHint(QPainter.SmoothPixmapTransform)
            painter.drawImage(QRect(x, y, size.width(), size.height()), self._image)
        elif self._text:
            painter.drawText(self.rect(), Qt.AlignCenter | Qt.TextWordWrap, self._text)
        painter.end()


class PreviewPanel(QWidget):
    """Shows the latest frame; polls at ``fps`` (cheap: only converts a new frame)."""

    def __init__(self, model, fps: float = 15.0, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.image_view = FrameView("starting the MuJoCo preview...")
        self.info_label = QLabel()
        # Its text changes with the engine's rate: a fixed height and a width the layout
        # ignores keep those changes from relaying out the window.
        self.info_label.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Fixed)
        self.info_label.setFixedHeight(self.info_label.fontMetrics().height() + 4)
        layout = QVBoxLayout(self)
        layout.addWidget(self.image_view, 1)
        layout.addWidget(self.info_label)
        self.frames_shown = 0
        self._seq = -1
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.refresh)
        self._timer.start(int(1000 / fps))

    def refresh(self) -> None:
        host = self._model.host
        # Paced to what is visible: the host's render thread renders only while this panel shows.
        host.render_wanted = self.isVisible()
        if not host.render_wanted:
            return
        if host.render_error:
            self.image_view.set_text(host.render_error)
            return
        seq, frame = host.latest_frame()
        if frame is None or seq == self._seq:
            return
        self._seq = seq
        self.image_view.set_image(frame_to_qimage(frame))
        self.frames_shown += 1
        engine = self._model.engine
        if engine is not None:
            st = engine.state
            motion = f" {st.motion}" if st.motion else ""
            text = f"mode: {st.mode}{motion}   engine {st.tick_stats.mean_rate_hz:.0f} Hz"
            if st.player_lost:      # the watchdog moves the robot: say so where the robot is shown
                text += f"   {st.player_lost}"
            note = getattr(host, "preview_note", None)
            if note and not st.player_lost:     # a model without the front_side camera: say which view
                text += "   free camera"
            if text != self.info_label.text():
                self.info_label.setText(text)
                self.info_label.setToolTip(note or "")
                self.info_label.setStyleSheet("color: #c62828; font-weight: bold" if st.player_lost else "")

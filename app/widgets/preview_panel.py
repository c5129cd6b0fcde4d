"""MuJoCo preview panel: the robot as commanded, rendered offscreen by the host's render thread."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QImage, QPixmap
from PySide6.QtWidgets import QLabel, QSizePolicy, QVBoxLayout, QWidget


def frame_to_qimage(frame: np.ndarray) -> QImage:
    """RGB uint8 (H, W, 3) -> QImage (a copy, so the array may change afterwards)."""
    frame = np.ascontiguousarray(frame)
    h, w, _ = frame.shape
    return QImage(frame.data, w, h, 3 * w, QImage.Format_RGB888).copy()


class PreviewPanel(QWidget):
    """Shows the latest frame; polls at ``fps`` (cheap: only converts a new frame)."""

    def __init__(self, model, fps: float = 15.0, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.image_label = QLabel("starting the MuJoCo preview...")
        self.image_label.setAlignment(Qt.AlignCenter)
        self.image_label.setMinimumSize(240, 180)
        self.image_label.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Expanding)
        self.info_label = QLabel()
        layout = QVBoxLayout(self)
        layout.addWidget(self.image_label, 1)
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
            self.image_label.setText(host.render_error)
            return
        seq, frame = host.latest_frame()
        if frame is None or seq == self._seq:
            return
        self._seq = seq
        pix = QPixmap.fromImage(frame_to_qimage(frame))
        size = self.image_label.size()
        if size.width() > 10 and size.height() > 10:
            pix = pix.scaled(size, Qt.KeepAspectRatio, Qt.SmoothTransformation)
        self.image_label.setPixmap(pix)
        self.frames_shown += 1
        engine = self._model.engine
        if engine is not None:
            st = engine.state
            motion = f" {st.motion}" if st.motion else ""
            self.info_label.setText(f"mode: {st.mode}{motion}   engine {st.tick_stats.mean_rate_hz:.0f} Hz")

"""Live skeleton feed panel: front and side views, tracking state, frame rate, source selector."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import (QComboBox, QFileDialog, QHBoxLayout, QLabel, QLineEdit, QPushButton,
                               QSizePolicy, QVBoxLayout, QWidget)

from app.live_feed import SOURCE_KINDS
from app.widgets.plot_items import FixedBoundsCurve

_STATE_COLOURS = {"tracking": "#2e7d32", "lost": "#ef6c00", "stalled": "#c62828", "off": "#757575"}


#: What a view can show at most, metres (x, y, width, height): its range is about 2 x 2.1 m,
#: widened by the locked aspect ratio in a wide panel.
VIEW_BOUNDS = (-4.0, -4.0, 8.0, 8.0)


def counters_text(stats) -> str:
    """A live source's non-zero counters (``SourceStats``), or '' when there are none.

    A stream whose datagrams arrive but are all thrown away shows "stalled 0 fps"; these say
    why (out of order, malformed, overflow) and whether the sender restarted its sequence.
    """
    if stats is None:
        return ""
    drops = [f"{n} {what}" for n, what in ((stats.dropped_out_of_order, "out of order"),
                                           (stats.dropped_malformed, "malformed"),
                                           (stats.dropped_overflow, "overflow")) if n]
    parts = [f"dropped {stats.dropped}: {', '.join(drops)}"] if drops else []
    restarts = getattr(stats, "restarts", 0)
    if restarts:
        parts.append(f"{restarts} sender restart{'s' if restarts != 1 else ''}")
    return "; ".join(parts)


def _source_stats(feed):
    """The feed's live-source counters, or None (demo and file feeds, or a feed that does not tell)."""
    stats_of = getattr(feed, "source_stats", None)
    return stats_of() if callable(stats_of) else None


class _View:
    """One 2D projection of the skeleton: bones as line pairs, joints as dots."""

    def __init__(self, title: str, horizontal: str):
        self.widget = pg.PlotWidget(title=title)
        self.widget.setAspectLocked(True)
        self.widget.setLabel("bottom", horizontal, units="m")
        self.widget.setLabel("left", "up", units="m")
        self.widget.setMouseEnabled(False, False)
        self.widget.setMinimumHeight(160)
        # Bare items with their style set once: PlotDataItem rebuilt pens, brushes and symbols
        # on every update (the panel refreshes 15 times a second).
        self.bones = FixedBoundsCurve(VIEW_BOUNDS, pen=pg.mkPen("#1565c0", width=3), connect="pairs",
                                      skipFiniteCheck=True)
        self.joints = pg.ScatterPlotItem(pen=None, symbol="o", size=7, brush=pg.mkBrush("#0d47a1"))
        self.widget.addItem(self.bones)
        self.widget.addItem(self.joints)
        self.widget.disableAutoRange()
        self.widget.setXRange(-1.0, 1.0)
        self.widget.setYRange(-1.1, 1.0)

    def set(self, x: np.ndarray, y: np.ndarray, pairs: np.ndarray) -> None:
        ok = np.isfinite(x) & np.isfinite(y)
        self.joints.setData(x=x[ok], y=y[ok])
        if pairs.size:
            good = ok[pairs[:, 0]] & ok[pairs[:, 1]]
            p = pairs[good].reshape(-1)
            self.bones.setData(x[p], y[p])
        else:
            self.bones.setData([], [])


class SkeletonPanel(QWidget):
    """Draws ``model.feed.latest()`` on each :meth:`refresh` (called by the window's frame timer)."""

    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.source_combo = QComboBox()
        self.source_combo.addItems(SOURCE_KINDS)
        self.argument_edit = QLineEdit()
        self.argument_edit.setPlaceholderText("file path, host:port or camera index")
        self.argument_edit.setToolTip("file: a path; osc, udp: host:port; camera: its index; "
                                      "demo: an optional demo:// URL")
        self.browse_button = QPushButton("Browse...")
        self.use_button = QPushButton("Use source")
        self.state_label = QLabel()
        # Its text changes with the frame rate: a fixed height and a width the layout ignores
        # keep each change from relaying out (and repainting) the whole window.
        self.state_label.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Fixed)
        self.state_label.setFixedHeight(self.state_label.fontMetrics().height() + 6)
        self.front = _View("front", "left-right")
        self.side = _View("side", "depth")
        # The text field on its own row: beside the selector and two buttons, the left dock left it
        # about 50 px ("file pa...").
        top = QHBoxLayout()
        top.addWidget(QLabel("Source:"))
        top.addWidget(self.source_combo, 1)
        top.addWidget(self.browse_button)
        top.addWidget(self.use_button)
        views = QHBoxLayout()
        views.addWidget(self.front.widget)
        views.addWidget(self.side.widget)
        layout = QVBoxLayout(self)
        layout.addLayout(top)
        layout.addWidget(self.argument_edit)
        layout.addWidget(self.state_label)
        layout.addLayout(views, 1)
        self.use_button.clicked.connect(self._use)
        model.sourceChanged.connect(lambda _label: self.show_source())
        self.show_source()
        self.browse_button.clicked.connect(self._browse)
        self._pairs_for: object = None
        self._pairs = np.empty((0, 2), dtype=int)
        self._last_time = None

    def show_source(self) -> None:
        """Show the running source's kind and argument (one started from the command line or settings)."""
        feed = self._model.feed
        if feed.kind:
            self.source_combo.setCurrentText(feed.kind)
            self.argument_edit.setText(feed.argument)

    def _use(self) -> None:
        try:
            self._model.set_source(self.source_combo.currentText(), self.argument_edit.text().strip())
        except Exception as exc:
            self._model.report_error(f"source: {exc}", repr(exc))

    def _browse(self) -> None:
        from app.widgets.library_panel import start_dir

        path, _ = QFileDialog.getOpenFileName(self, "Skeleton file", start_dir(self._model),
                                              "Skeletons (*.txt *.bvh *.csv);;All files (*)")
        if path:
            self.source_combo.setCurrentText("file")
            self.argument_edit.setText(path)

    def refresh(self) -> None:
        feed = self._model.feed
        state = feed.tracking_state()
        rec = f" &nbsp; <b style='color:#c62828'>REC {feed.recorded_frames()} frames</b>" if feed.recording else ""
        counters = counters_text(_source_stats(feed))
        # Before the label: in a narrow dock the line is cut at the right, and the counters say why
        # a stream stalls.
        counters = f" &nbsp; <span style='color:#ef6c00'>{counters}</span>" if counters else ""
        text = (f"<b style='color:{_STATE_COLOURS[state]}'>{state}</b> &nbsp; {feed.frame_rate():.0f} fps"
                f"{counters} &nbsp; {feed.label}{rec}")
        if text != self.state_label.text():      # a new text asks the window for a new layout
            self.state_label.setText(text)
        sample = feed.latest()
        if sample is None or sample.frame.time == self._last_time:
            return
        self._last_time = sample.frame.time
        frame = sample.frame
        js = frame.joint_set
        if js is not self._pairs_for:
            self._pairs_for = js
            self._pairs = np.array([(j, p) for j, p in enumerate(js.parents) if p >= 0], dtype=int).reshape(-1, 2)
        pos = frame.positions
        centre = np.nanmean(pos, axis=0) if np.isfinite(pos).any() else np.zeros(3)
        rel = pos - centre
        # Camera frame: +x right of the sensor, +y up, +z away; the person faces the sensor.
        self.front.set(-rel[:, 0], rel[:, 1], self._pairs)
        self.side.set(-rel[:, 2], rel[:, 1], self._pairs)

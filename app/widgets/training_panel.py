"""Training progress: loss curve, oscillator frequencies and amplitudes converging,
per-joint error, progress bar and cancel.

Progress arrives as ``model.trainingProgress`` (already rate-limited by the
worker); it is stored and drawn by :meth:`refresh` on the window's timer.
"""

from __future__ import annotations

import time

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QGridLayout, QHBoxLayout, QLabel, QProgressBar, QPushButton, QVBoxLayout, QWidget

#: Points kept per curve: older halves are thinned 2:1 beyond this (long population runs).
MAX_POINTS = 400
#: Seconds between redraws of the training plots (they change slowly; dozens of curves).
REDRAW_S = 0.2
_COLOURS = ["#1565c0", "#c62828", "#2e7d32", "#ef6c00", "#6a1b9a", "#00838f", "#5d4037", "#ad1457"]


def _thin(values: list) -> list:
    """Keep every second point of the older half (the recent half stays dense)."""
    half = len(values) // 2
    return values[:half:2] + values[half:]


def _plot(title: str, left: str) -> pg.PlotWidget:
    w = pg.PlotWidget(title=title)
    w.setLabel("left", left)
    w.setLabel("bottom", "iteration")
    w.setMouseEnabled(False, False)
    w.setMinimumHeight(70)
    return w


class TrainingPanel(QWidget):
    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.title_label = QLabel("No training yet: record or select a motion, then Train.")
        self.progress_bar = QProgressBar()
        self.progress_bar.setRange(0, 1)
        self.progress_bar.setValue(0)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.loss_plot = _plot("loss (mean NRMSE %)", "%")
        self.freq_plot = _plot("oscillator frequencies", "Hz")
        self.amp_plot = _plot("oscillator amplitudes", "deg")
        self.error_plot = pg.PlotWidget(title="per-joint error (NRMSE %)")
        self.error_plot.setMouseEnabled(False, False)
        self.error_plot.setMinimumHeight(70)
        self.loss_curve = self.loss_plot.plot([], [], pen=pg.mkPen("#c62828", width=2))
        self._bars: pg.BarGraphItem | None = None
        self._series_curves: dict[tuple[str, str, int], pg.PlotDataItem] = {}
        top = QHBoxLayout()
        top.addWidget(self.title_label, 1)
        top.addWidget(self.progress_bar)
        top.addWidget(self.cancel_button)
        grid = QGridLayout()
        grid.addWidget(self.loss_plot, 0, 0)
        grid.addWidget(self.error_plot, 0, 1)
        grid.addWidget(self.freq_plot, 1, 0)
        grid.addWidget(self.amp_plot, 1, 1)
        layout = QVBoxLayout(self)
        layout.addLayout(top)
        layout.addLayout(grid, 1)
        self.cancel_button.clicked.connect(model.cancel_training)
        model.trainingStarted.connect(self._started)
        model.trainingProgress.connect(self._progress)
        model.trainingFinished.connect(self._finished)
        model.trainingEnded.connect(self._ended)
        self._reset()

    def _reset(self) -> None:
        self.iterations: list[int] = []
        self.losses: list[float] = []
        self.series: dict[tuple[str, str, int], list[tuple[int, float]]] = {}
        self._k = 0
        self._dirty = True
        self._last_redraw = 0.0
        for c in self._series_curves.values():
            self.freq_plot.removeItem(c)
            self.amp_plot.removeItem(c)
        self._series_curves.clear()

    def _started(self, what: str) -> None:
        self._reset()
        self.title_label.setText(f"Training: {what}")
        self.progress_bar.setRange(0, 0)  # busy until the learner tells how far it is
        self.cancel_button.setEnabled(True)

    def _progress(self, info) -> None:
        # A running index across stages and methods, so curves never run backwards.
        self._k += 1
        self.iterations.append(self._k)
        self.losses.append(float(info.loss))
        if len(self.iterations) > MAX_POINTS:
            self.iterations, self.losses = _thin(self.iterations), _thin(self.losses)
        for kind, table in (("f", info.frequencies_hz), ("a", info.amplitudes)):
            for joint, values in table.items():
                for i, v in enumerate(values):
                    points = self.series.setdefault((kind, joint, i), [])
                    points.append((self._k, float(v)))
                    if len(points) > MAX_POINTS:
                        self.series[(kind, joint, i)] = _thin(points)
        budget = getattr(getattr(self._model, "training_settings", None), "budget", None)
        if budget and info.rollouts:
            self.progress_bar.setRange(0, int(budget))
            self.progress_bar.setValue(min(int(info.rollouts), int(budget)))
        self.title_label.setText(f"Training {info.learner}: {info.stage} iteration {info.iteration},"
                                 f" loss {info.loss:.2f} %")
        self._dirty = True

    def _finished(self, result) -> None:
        scores = result.scores
        self.title_label.setText(
            f"{result.optimizer}: trained in {result.seconds:.1f} s, mean error "
            f"{np.mean([s.nrmse for s in scores]) if scores else float('nan'):.2f} %")
        self.error_plot.clear()
        if scores:
            x = np.arange(len(scores))
            h = np.array([min(s.nrmse, 100.0) for s in scores])
            brushes = ["#2e7d32" if s.converged else "#c62828" for s in scores]
            self._bars = pg.BarGraphItem(x=x, height=h, width=0.7, brushes=brushes)
            self.error_plot.addItem(self._bars)
            ax = self.error_plot.getAxis("bottom")
            ax.setTicks([[(i, s.joint.replace("_shoulder", "_sh")) for i, s in enumerate(scores)]])

    def _ended(self) -> None:
        self.progress_bar.setRange(0, 1)
        self.progress_bar.setValue(1)
        self.cancel_button.setEnabled(False)

    def refresh(self) -> None:
        now = time.monotonic()
        if not self._dirty or now - self._last_redraw < REDRAW_S:
            return
        self._last_redraw = now
        self._dirty = False
        self.loss_curve.setData(self.iterations, self.losses)
        for n, (key, points) in enumerate(sorted(self.series.items())):
            curve = self._series_curves.get(key)
            if curve is None:
                plot = self.freq_plot if key[0] == "f" else self.amp_plot
                curve = plot.plot([], [], pen=pg.mkPen(_COLOURS[n % len(_COLOURS)], width=1))
                self._series_curves[key] = curve
            xs, ys = zip(*points)
            curve.setData(xs, ys)

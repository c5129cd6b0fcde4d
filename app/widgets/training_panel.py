"""Training progress: loss curve, oscillator frequencies and amplitudes converging,
per-joint error, progress bar and cancel.

Progress arrives as ``model.trainingProgress`` (already rate-limited by the
worker); it is stored and drawn by :meth:`refresh` on the window's timer.

Drawing cost is what matters here: a population learner reports every joint's
oscillators (the demo: 6 joints x 2 harmonics x 2 kinds = 24 series; up to 72).
With one auto-ranged pyqtgraph item per series a redraw (data + repaint) took
43 ms for 24 series and 95 ms for 72, all in one pass of the event loop, and
these were the GUI's 120-240 ms stalls during a PSO run (``python -m app
--bench``). Now the series of one plot are a few items (one per colour,
NaN-separated, ``connect="finite"``), the ranges are set by hand with
hysteresis (a range change rebuilds the axes), and one plot is redrawn per
frame tick: 17-21 ms per redraw, about 7 ms per tick.
"""

from __future__ import annotations

import time

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QGridLayout, QHBoxLayout, QLabel, QProgressBar, QPushButton, QVBoxLayout, QWidget

#: Points kept per curve: older halves are thinned 2:1 beyond this (long population runs).
MAX_POINTS = 400
#: Seconds between redraws of the training plots (they change slowly; dozens of curves).
REDRAW_S = 0.25
#: Readable at the default window size (issue 16: the four plots were about 10 px tall).
PLOT_MIN_HEIGHT = 120
#: Runs of at most this many iterations are drawn as dots too: the fast learner reports once,
#: and one point drawn with a line alone is invisible (its plots looked empty after training).
MARKER_MAX_POINTS = 3
_COLOURS = ["#1565c0", "#c62828", "#2e7d32", "#ef6c00", "#6a1b9a", "#00838f", "#5d4037", "#ad1457"]


def _thin(values: list) -> list:
    """Keep every second point of the older half (the recent half stays dense)."""
    half = len(values) // 2
    return values[:half:2] + values[half:]


def _duration(seconds: float) -> str:
    """A training time as people read it: the fast learner's 30 ms is not "0.0 s"."""
    return f"{seconds * 1000:.0f} ms" if seconds < 1.0 else f"{seconds:.1f} s"


def _markers(n_points: int, colour: str) -> dict:
    """``setData`` options: dots on short runs (see :data:`MARKER_MAX_POINTS`), none on long ones (cost)."""
    if 0 < n_points <= MARKER_MAX_POINTS:
        return {"symbol": "o", "symbolSize": 7, "symbolBrush": colour, "symbolPen": None}
    return {"symbol": None}


def _plot(title: str, left: str) -> pg.PlotWidget:
    w = pg.PlotWidget(title=title)
    w.setLabel("left", left)
    w.setLabel("bottom", "iteration")
    w.setMouseEnabled(False, False)
    w.setMinimumHeight(PLOT_MIN_HEIGHT)
    w.disableAutoRange()  # ranges are set in refresh(), once, with hysteresis
    return w


class _Range:
    """A plot's view range that moves rarely: pyqtgraph rebuilds its axes on every change.

    x grows in steps of doubling; y grows at once (10 % margin) and shrinks only
    when it is more than twice as tall as the data need.
    """

    def __init__(self, plot: pg.PlotWidget):
        self.plot = plot
        self.x_hi = 0.0
        self.y: tuple[float, float] | None = None

    def reset(self) -> None:
        self.x_hi, self.y = 0.0, None

    def fit(self, x_max: float, y: np.ndarray) -> None:
        if x_max > self.x_hi:
            self.x_hi = float(max(16.0, 2.0 ** np.ceil(np.log2(max(x_max, 1.0)))))
            self.plot.setXRange(0.0, self.x_hi, padding=0.0)
        finite = y[np.isfinite(y)]
        if finite.size == 0:
            return
        lo, hi = float(finite.min()), float(finite.max())
        # A flat series (a fixed frequency, a two-iteration run) still gets a readable range.
        span = max(hi - lo, 0.2 * max(abs(lo), abs(hi)), 1e-3)
        want = (lo - 0.1 * span, hi + 0.1 * span)
        if self.y is not None:
            cur_lo, cur_hi = self.y
            if cur_lo <= lo and hi <= cur_hi and (cur_hi - cur_lo) <= 2.0 * (want[1] - want[0]):
                return
        self.y = want
        self.plot.setYRange(*want, padding=0.0)


class TrainingPanel(QWidget):
    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.title_label = QLabel("No training yet: record or select a motion, then Train.")
        self.title_label.setWordWrap(True)   # a comparison's title is long: wrapped, it does not widen the dock
        self.progress_bar = QProgressBar()
        self.progress_bar.setRange(0, 1)
        self.progress_bar.setValue(0)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        # The learners report their fit's own loss; the result is scored afterwards on the joints that
        # move >= 10 degrees (core.optim.metrics.score_motion), so the two may differ: both are shown.
        self.loss_plot = _plot("loss, mean NRMSE % (star: result)", "%")
        self.freq_plot = _plot("oscillator frequencies", "Hz")
        self.amp_plot = _plot("oscillator amplitudes", "deg")
        self.error_plot = pg.PlotWidget(title="per-joint error (NRMSE %)")
        self.error_plot.setMouseEnabled(False, False)
        self.error_plot.setMinimumHeight(PLOT_MIN_HEIGHT)
        self.loss_curve = self.loss_plot.plot([], [], pen=pg.mkPen("#c62828", width=2))
        self.result_point = self.loss_plot.plot([], [], pen=None, symbol="star", symbolSize=16,
                                                symbolBrush="#2e7d32", symbolPen="#1b5e20")
        # Said in the oscillator plots when the learned motion has none (no steady rhythm found).
        self.no_oscillators = {kind: pg.TextItem("", color="#c8c8c8", anchor=(0.5, 0.5))
                               for kind in ("f", "a")}
        for kind, plot in (("f", self.freq_plot), ("a", self.amp_plot)):
            plot.addItem(self.no_oscillators[kind], ignoreBounds=True)
        # One item per colour and plot; each draws many series separated by NaN.
        self._colour_curves = {
            kind: [plot.plot([], [], pen=pg.mkPen(c, width=1), connect="finite") for c in _COLOURS]
            for kind, plot in (("f", self.freq_plot), ("a", self.amp_plot))}
        self._ranges = {"loss": _Range(self.loss_plot), "f": _Range(self.freq_plot), "a": _Range(self.amp_plot)}
        self._bars: pg.BarGraphItem | None = None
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
        #: (kind "f"/"a", joint, oscillator index) -> (iterations, values), thinned like the loss.
        self.series: dict[tuple[str, str, int], tuple[list[int], list[float]]] = {}
        self._k = 0
        self._what = getattr(self, "_what", "")
        self._dirty = True
        self._last_redraw = 0.0
        self._status = ""
        self._rollouts = 0
        self._to_draw: list[str] = []   # plots still to redraw, one per refresh()
        for r in self._ranges.values():
            r.reset()
        self.result_point.setData([], [])
        for item in self.no_oscillators.values():
            item.setText("")

    def _started(self, what: str) -> None:
        self._reset()
        self._what = what
        self._finished_text = ""
        self.title_label.setText(f"Training: {what}")
        self.progress_bar.setRange(0, 0)  # busy until the learner tells how far it is
        self.cancel_button.setEnabled(True)

    def _progress(self, info) -> None:
        # Only bookkeeping here (up to 30 per second); widgets change in refresh().
        # A running index across stages and methods, so curves never run backwards.
        self._k += 1
        self.iterations.append(self._k)
        self.losses.append(float(info.loss))
        if len(self.iterations) > MAX_POINTS:
            self.iterations, self.losses = _thin(self.iterations), _thin(self.losses)
        for kind, table in (("f", info.frequencies_hz), ("a", info.amplitudes)):
            for joint, values in table.items():
                for i, v in enumerate(values):
                    key = (kind, joint, i)
                    xs, ys = self.series.get(key) or ([], [])
                    xs.append(self._k)
                    ys.append(float(v))
                    if len(xs) > MAX_POINTS:
                        xs, ys = _thin(xs), _thin(ys)
                    self.series[key] = (xs, ys)
        self._rollouts = int(info.rollouts or 0)
        # Says what runs: the learner of this message, and the comparison it belongs to.
        head = (f"Comparing ({self._what.split(':', 1)[1].strip()}): now {info.learner}"
                if self._what.startswith("comparison") else f"Training {info.learner}")
        self._status = f"{head}: {info.stage} iteration {info.iteration}, loss {info.loss:.2f} %"
        self._dirty = True

    def _finished(self, result) -> None:
        scores = result.scores
        self._dirty = False  # the final title below must not be overwritten by a pending refresh
        self.title_label.setText(
            f"{result.optimizer}: trained in {_duration(result.seconds)}, mean error "
            f"{np.mean([s.nrmse for s in scores]) if scores else float('nan'):.2f} %")
        self._to_draw = []
        for part in ("loss", "f", "a"):
            self._draw(part)
        if scores:
            self.result_point.setData([float(self._k + 1)], [float(np.mean([s.nrmse for s in scores]))])
            self._draw("loss")
        self._say_no_oscillators(getattr(result, "motion", None))
        self.error_plot.clear()
        if scores:
            x = np.arange(len(scores))
            h = np.array([min(s.nrmse, 100.0) for s in scores])
            brushes = ["#2e7d32" if s.converged else "#c62828" for s in scores]
            self._bars = pg.BarGraphItem(x=x, height=h, width=0.7, brushes=brushes)
            self.error_plot.addItem(self._bars)
            ax = self.error_plot.getAxis("bottom")
            ax.setTicks([[(i, s.joint.replace("_shoulder", "_sh")) for i, s in enumerate(scores)]])

    def _say_no_oscillators(self, motion) -> None:
        """An empty oscillator plot says why: the motion holds no oscillator (no steady rhythm was found)."""
        joints = getattr(motion, "joints", None)
        if joints is None or any(j.rhythmic.n_oscillators for j in joints):
            return
        for kind, plot in (("f", self.freq_plot), ("a", self.amp_plot)):
            item = self.no_oscillators[kind]
            item.setText("no oscillators: no steady rhythm was found,\nthe goals carry the motion")
            (x0, x1), (y0, y1) = plot.viewRange()
            item.setPos(0.5 * (x0 + x1), 0.5 * (y0 + y1))

    def _ended(self) -> None:
        # The run is over: no pending progress text may come back after this.
        self._dirty = False
        self._to_draw = ["loss", "f", "a"]
        outcome = getattr(self._model, "training_outcome", "") or "ended"
        if self._what.startswith("comparison"):
            self.title_label.setText(f"Comparison {outcome}: {self._what.split(':', 1)[1].strip()}"
                                     + (" (see the table in Optimiser)" if outcome == "finished" else ""))
        elif outcome != "finished":
            self.title_label.setText(f"Training {outcome}: {self._what}"
                                     + (" (the old model is kept)" if outcome == "cancelled" else ""))
        self.progress_bar.setRange(0, 1)
        self.progress_bar.setValue(1)
        self.cancel_button.setEnabled(False)

    def refresh(self) -> None:
        """Called by the window's frame timer: starts a redraw at most every :data:`REDRAW_S`.

        A redraw updates one plot per call (loss, frequencies, amplitudes on three
        consecutive frames), so each plot's repaint lands in a different pass of the
        event loop instead of one long stall.
        """
        if self._to_draw:
            self._draw(self._to_draw.pop(0))
            return
        now = time.monotonic()
        if not self._dirty or now - self._last_redraw < REDRAW_S:
            return
        self._last_redraw = now
        self._dirty = False
        budget = getattr(getattr(self._model, "training_settings", None), "budget", None)
        if budget and self._rollouts:
            if self.progress_bar.maximum() != int(budget):
                self.progress_bar.setRange(0, int(budget))
            self.progress_bar.setValue(min(self._rollouts, int(budget)))
        self.title_label.setText(self._status)
        self._to_draw = ["f", "a"]
        self._draw("loss")

    def _draw(self, part: str) -> None:
        """Redraw one plot: ``"loss"``, ``"f"`` (frequencies) or ``"a"`` (amplitudes)."""
        if part == "loss":
            x = np.asarray(self.iterations, dtype=float)
            y = np.asarray(self.losses, dtype=float)
            self.loss_curve.setData(x, y, **_markers(x.size, "#c62828"))
            star = self.result_point.yData
            if star is not None and len(star):       # the scored result stays in view
                x, y = np.append(x, self.result_point.xData), np.append(y, star)
            if x.size:
                self._ranges["loss"].fit(x[-1], y)
            return
        keys = sorted(k for k in self.series if k[0] == part)
        xs_by_colour: list[list[np.ndarray]] = [[] for _ in _COLOURS]
        ys_by_colour: list[list[np.ndarray]] = [[] for _ in _COLOURS]
        gap = np.array([np.nan])
        for n, key in enumerate(keys):
            sx, sy = self.series[key]
            c = n % len(_COLOURS)
            xs_by_colour[c] += [np.asarray(sx, dtype=float), gap]
            ys_by_colour[c] += [np.asarray(sy, dtype=float), gap]
        all_y = []
        for curve, colour, cx, cy in zip(self._colour_curves[part], _COLOURS, xs_by_colour, ys_by_colour):
            if cx:
                cy_arr = np.concatenate(cy)
                curve.setData(np.concatenate(cx), cy_arr, connect="finite", **_markers(self._k, colour))
                all_y.append(cy_arr)
            elif curve.xData is not None and len(curve.xData):
                curve.setData([], [])
        if all_y and self._k:
            self._ranges[part].fit(self._k, np.concatenate(all_y))

    def preferred_height(self) -> int:
        """Dock height that shows the two rows of plots at their minimum height."""
        return 2 * PLOT_MIN_HEIGHT + self.title_label.sizeHint().height() + 60

    @property
    def n_series(self) -> int:
        """Oscillator series drawn (frequencies and amplitudes)."""
        return len(self.series)

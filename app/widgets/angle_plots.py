"""Joint-angle plots: demonstration, learned rollout and commanded angles, live.

Redrawn by the window's frame timer from ``model.telemetry`` (the latest
window of samples), never per sample. Each trace can be switched off (a
switched-off trace is not drawn at all); the commanded trace is drawn thin and
underneath, so when the three agree the blue and grey stay visible on top of it.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QCheckBox, QComboBox, QHBoxLayout, QLabel, QVBoxLayout, QWidget

from app.widgets.plot_items import FixedBoundsCurve

# One pixel wide: Qt strokes a wider line as a polygon, which cost 40 % more per redraw of three
# traces (1.5 vs 0.9 ms a plot, 90 redraws a second); the colours are darker to make up for it.
_PENS = {
    "demonstration": pg.mkPen("#616161", width=1, style=pg.QtCore.Qt.DashLine),
    "learned": pg.mkPen("#1e88e5", width=1),
    "commanded": pg.mkPen("#e53935", width=1),
}
#: Drawing order (higher on top): commanded underneath, the demonstration's dashes on top.
_Z = {"commanded": 0, "learned": 1, "demonstration": 2}
SERIES = ("demonstration", "learned", "commanded")
_TITLES = {"demonstration": "- - demonstration", "learned": "\u2014 learned rollout", "commanded": "\u2014 commanded"}
_COLOURS = {"demonstration": "#757575", "learned": "#1565c0", "commanded": "#c62828"}
DEFAULT_JOINTS = ("r_shoulder_pitch", "r_elbow", "l_shoulder_pitch")
#: Seconds of history shown.
WINDOW_S = 20.0
#: Frames between checks of the vertical range.
RANGE_EVERY = 15
#: Points drawn per trace at most (every k-th sample beyond): a plot is ~450 px wide, and
#: pyqtgraph's cost per redraw grows with the points.
MAX_POINTS = 300


def _bounds(lo: float, hi: float) -> tuple[float, float, float, float]:
    """The plot's view (the last WINDOW_S seconds, ``lo`` to ``hi`` degrees) as (x, y, width, height)."""
    return (-WINDOW_S, lo, WINDOW_S, hi - lo)


class AnglePlotsPanel(QWidget):
    """A few stacked plots, each with its own joint selector."""

    def __init__(self, model, n_plots: int = 3, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        names = list(model.profile.joint_names)
        layout = QVBoxLayout(self)
        legend = QHBoxLayout()
        self.toggles: dict[str, QCheckBox] = {}
        self._prefs = None
        for s in SERIES:
            box = QCheckBox(_TITLES[s])
            box.setChecked(True)
            box.setStyleSheet(f"QCheckBox {{ color: {_COLOURS[s]}; font-weight: bold; }}")
            box.setToolTip(f"show the {s} trace")
            box.toggled.connect(lambda on, name=s: self._toggled(name, on))
            self.toggles[s] = box
            legend.addWidget(box)
        legend.addWidget(QLabel("(last 20 s)"))
        legend.addStretch(1)
        layout.addLayout(legend)
        self.selectors: list[QComboBox] = []
        self.plots: list[pg.PlotWidget] = []
        self.curves: list[dict] = []
        for k in range(n_plots):
            row = QHBoxLayout()
            combo = QComboBox()
            combo.addItems(names)
            want = DEFAULT_JOINTS[k % len(DEFAULT_JOINTS)]
            if want in names:
                combo.setCurrentText(want)
            plot = pg.PlotWidget()
            plot.setLabel("left", "deg")
            plot.setMouseEnabled(False, False)
            plot.setMinimumHeight(60)
            # Fixed ranges: pyqtgraph rebuilds its axes whenever a range changes, and autoranging
            # a scrolling window changes it every frame (most of the painting cost).
            plot.disableAutoRange()
            plot.setXRange(-WINDOW_S, 0.0, padding=0.0)
            plot.setYRange(-10.0, 10.0, padding=0.0)
            # Bare curve items: PlotDataItem's per-call bookkeeping (datasets, symbols, downsampling
            # modes) was most of each redraw's cost for three short lines.
            curves = {s: FixedBoundsCurve(_bounds(-10.0, 10.0), pen=_PENS[s], skipFiniteCheck=True) for s in SERIES}
            for s, curve in curves.items():
                curve.setZValue(_Z[s])
                plot.addItem(curve)
            row.addWidget(combo)
            row.addWidget(plot, 1)
            layout.addLayout(row, 1)
            self.selectors.append(combo)
            self.plots.append(plot)
            self.curves.append(curves)
        self.redraws = 0
        self._ranges: list[tuple[float, float]] = [(-10.0, 10.0)] * n_plots

    def refresh(self) -> None:
        t, data = self._model.telemetry.window()
        if t.size > MAX_POINTS:
            step = -(-t.size // MAX_POINTS)
            keep = np.arange(t.size - 1, -1, -step)[::-1]        # the newest sample is always drawn
            t, data = t[keep], data[:, keep]
        joint_index = {n: i for i, n in enumerate(self._model.profile.joint_names)}
        check_range = self.redraws % RANGE_EVERY == 0
        for k, (combo, curves) in enumerate(zip(self.selectors, self.curves)):
            j = joint_index[combo.currentText()]
            column = data[:, :, j]
            for s, series in enumerate(SERIES):
                if not self.toggles[series].isChecked():
                    continue
                y = column[s]
                ok = np.isfinite(y)
                curves[series].setData(t[ok], y[ok])
            if check_range:
                self._fit_range(k, column)
        self.redraws += 1

    def shown(self, series: str) -> bool:
        return self.toggles[series].isChecked()

    def _toggled(self, series: str, on: bool) -> None:
        for curves in self.curves:
            curves[series].setVisible(on)
            if not on:
                curves[series].setData([], [])
        if self._prefs is not None:
            self._prefs.setValue(f"plots/show_{series}", on)

    def remember(self, prefs) -> None:
        """Restore the trace toggles from ``prefs`` (QSettings) and keep them there."""
        self._prefs = None
        for s, box in self.toggles.items():
            v = prefs.value(f"plots/show_{s}")
            if v is not None:
                box.setChecked(str(v).lower() in ("true", "1"))
        self._prefs = prefs

    def _fit_range(self, k: int, column: np.ndarray) -> None:
        # Grow at once to show everything; shrink only when the data use under half the range.
        finite = column[np.isfinite(column)]
        if finite.size == 0:
            return
        lo, hi = float(finite.min()), float(finite.max())
        cur_lo, cur_hi = self._ranges[k]
        span = max(hi - lo, 10.0)
        inside = cur_lo <= lo and hi <= cur_hi
        if inside and (hi - lo) > 0.5 * (cur_hi - cur_lo):
            return
        new = (lo - 0.1 * span, hi + 0.1 * span)
        self._ranges[k] = new
        self.plots[k].setYRange(*new, padding=0.0)
        for curve in self.curves[k].values():
            curve.set_bounds(_bounds(*new))

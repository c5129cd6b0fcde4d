"""Live plot items: fixed bounds that follow the view (no per-update bounds from the data)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")


def test_a_fixed_bounds_curve_reports_the_bounds_it_was_given_whatever_its_data(qtbot):
    import pyqtgraph as pg

    from app.widgets.plot_items import FixedBoundsCurve

    plot = pg.PlotWidget()
    qtbot.addWidget(plot)
    curve = FixedBoundsCurve((-20.0, -10.0, 20.0, 20.0), pen="r", skipFiniteCheck=True)
    plot.addItem(curve)
    curve.setData(np.linspace(-20, 0, 50), 5 * np.sin(np.linspace(0, 6, 50)))
    r = curve.boundingRect()
    assert (r.left(), r.top(), r.width(), r.height()) == (-20.0, -10.0, 20.0, 20.0)
    curve.set_bounds((-20.0, -50.0, 20.0, 100.0))
    curve.setData(np.linspace(-20, 0, 50), np.full(50, 1e6))       # far outside: clipped by the view
    r = curve.boundingRect()
    assert (r.top(), r.height()) == (-50.0, 100.0)
    assert len(curve.xData) == 50


def test_the_angle_plots_curves_follow_their_plots_vertical_range(qtbot):
    from app.model import AppModel
    from app.widgets.angle_plots import WINDOW_S, AnglePlotsPanel

    model = AppModel("bioloid", preview=False)
    try:
        panel = AnglePlotsPanel(model)
        qtbot.addWidget(panel)
        panel._fit_range(0, np.array([[[-80.0], [95.0], [10.0]]]).reshape(3, 1))
        lo, hi = panel._ranges[0]
        assert lo < -80.0 and hi > 95.0
        for curve in panel.curves[0].values():
            r = curve.boundingRect()
            assert (r.left(), r.width()) == (-WINDOW_S, WINDOW_S)
            assert r.top() == pytest.approx(lo) and r.top() + r.height() == pytest.approx(hi)
    finally:
        model.shutdown()

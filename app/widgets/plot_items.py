"""Plot items for live plots whose view never autoranges.

pyqtgraph computes a curve's bounding rectangle from its data after every
``setData`` (NaN-aware min and max over every point, then the pixel size of
the pen): for the live plots, nine curves redrawn 30 times a second, that was
a quarter of the GUI thread's time. Their views have fixed ranges and clip
their children, so a curve's bounds can simply be the view's area.
"""

from __future__ import annotations

import pyqtgraph as pg
from PySide6.QtCore import QRectF


class FixedBoundsCurve(pg.PlotCurveItem):
    """A ``PlotCurveItem`` whose bounding rectangle is given (:meth:`set_bounds`), not computed from its data.

    Parameters
    ----------
    bounds : tuple (x, y, width, height)
        In data coordinates: what the view shows (points outside are clipped by the view).
    **kwargs
        As for ``pg.PlotCurveItem``.
    """

    def __init__(self, bounds: tuple[float, float, float, float], **kwargs):
        self._fixed = QRectF(*bounds)
        super().__init__(**kwargs)

    def set_bounds(self, bounds: tuple[float, float, float, float]) -> None:
        """New bounds (x, y, width, height), data coordinates."""
        rect = QRectF(*bounds)
        if rect != self._fixed:
            self.prepareGeometryChange()
            self._fixed = rect

    def boundingRect(self) -> QRectF:  # noqa: N802 - Qt's name
        return self._fixed

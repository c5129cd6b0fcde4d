"""The control room reads at its default size (1600x1000): plot heights, table columns and
rows, the reset-layout action, and errors shown in a banner that does not block the e-stop."""

from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings, Qt  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from app.model import AppModel  # noqa: E402
from core.io.library import Motion  # noqa: E402

WAIT_MS = 30000


@pytest.fixture
def window(qtbot, tmp_path):
    model = AppModel("bioloid", preview=False)
    win = MainWindow(model, QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat))
    win.show()
    qtbot.waitExposed(win)
    qtbot.waitUntil(lambda: win.servos.table.viewport().height() > 100, timeout=WAIT_MS)
    yield win
    win.shutdown()
    win.close()


def _visible_columns(table) -> list[str]:
    """Header labels of the columns wholly inside the table's viewport."""
    header, width = table.horizontalHeader(), table.viewport().width()
    out = []
    for c in range(table.columnCount()):
        x = header.sectionViewportPosition(c)
        if x >= 0 and x + header.sectionSize(c) <= width + 1:
            out.append(table.horizontalHeaderItem(c).text())
    return out


def test_default_size_and_readable_training_plots(window):
    assert (window.width(), window.height()) == (1600, 1000)
    t = window.training
    for plot in (t.loss_plot, t.error_plot, t.freq_plot, t.amp_plot):
        assert plot.isVisible() and plot.height() >= 120, plot.height()


def test_servo_table_shows_every_column_and_row(window):
    table = window.servos.table
    assert _visible_columns(table) == ["id", "joint", "pos deg", "load %", "temp C", "volt V", "torque", "alarm"]
    rows = sum(table.rowHeight(r) for r in range(table.rowCount()))
    assert table.rowCount() == 18 and rows <= table.viewport().height()


def test_library_table_shows_its_last_column(window):
    window.model.add_motion(Motion(name="a rather long motion name for the table"))
    window.docks["library"].raise_()
    table = window.library.table
    assert _visible_columns(table)[-1] == "model"


def test_panels_fill_their_docks_and_scroll_only_when_the_dock_is_smaller(qtbot, window):
    # A word-wrapped label made a dock's scroll area size its panel to the preferred height: the
    # timeline's trims row was scrolled out of sight at the default size, the training plots cut.
    window.model.add_motion(Motion(name="a motion whose long description wraps over several lines"))
    tl = window.timeline
    for key, panel in (("timeline", tl), ("training", window.training), ("skeleton", window.skeleton)):
        area = window.docks[key].widget()
        window.docks[key].raise_()
        qtbot.waitUntil(lambda: panel.isVisible(), timeout=WAIT_MS)
        if area.viewport().height() >= panel.minimumSizeHint().height():
            assert panel.height() <= area.viewport().height() + 1, key
            assert not area.verticalScrollBar().isVisible(), key
    button = tl.reset_trims_button
    assert button.visibleRegion().boundingRect().size() == button.size()
    label = tl.info_label
    assert label.height() >= label.heightForWidth(label.width())        # every line of the note


def test_reset_layout_brings_every_panel_back(qtbot, window):
    window.docks["servos"].setFloating(True)
    window.docks["training"].close()
    window.docks["preview"].close()
    window.reset_layout_action.trigger()
    qtbot.waitUntil(lambda: window.docks["training"].isVisible(), timeout=WAIT_MS)
    assert not any(d.isFloating() for d in window.docks.values())
    assert window.docks["servos"].isVisible() and window.docks["preview"].isVisible()
    qtbot.waitUntil(lambda: window.training.loss_plot.height() >= 120, timeout=WAIT_MS)
    assert window.estop_toolbar.isVisible()


def test_errors_show_in_a_banner_that_leaves_the_stop_working(qtbot, window):
    banner = window.error_banner
    assert not banner.isVisible()
    window.model.report_error("open show.upglib: not a motion library")
    assert banner.isVisible() and "not a motion library" in banner.message_label.text()
    window.model.report_error("servo port /dev/ttyUSB0: could not open " + "and a very long reason " * 20)
    assert "+1 more" in banner.message_label.text()
    qtbot.wait(50)
    assert window.width() == 1600          # a long message never widens the window
    # Nothing waits for the banner: the stop works at once, by key and by button.
    qtbot.keyClick(window.plots, Qt.Key_Escape)
    assert window.model.estop_latched
    qtbot.mouseClick(banner.details_button, Qt.LeftButton)
    assert window.docks["errors"].isVisible() and window.errors.list.count() == 2
    qtbot.mouseClick(banner.dismiss_button, Qt.LeftButton)
    assert not banner.isVisible()

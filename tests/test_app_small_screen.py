"""The control room on a laptop screen, and its tab bars.

Until 24 Dec the window could not be made smaller than 1334x949 (the sum of the docks' panels'
minimum sizes) and opened at 1600x1000 whatever the screen: on a 1366x768 laptop the bottom docks
(the transport's Stop) were off the screen. And the first-run layout left stale tab bars drawn over
the docks ("Training | Errors" twice, one over the Transport's title), on X11 as offscreen.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QPoint, QRect, QSettings, QSize  # noqa: E402

from app.main_window import MainWindow, first_run_size  # noqa: E402
from app.model import AppModel  # noqa: E402
from tests.small_screen_driver import drawn_tab_bars, tab_groups  # noqa: E402

WAIT_MS = 30000
REPO = Path(__file__).resolve().parent.parent


def _window(qtbot, path, size=None):
    model = AppModel("bioloid", preview=False)
    win = MainWindow(model, QSettings(str(path), QSettings.IniFormat))
    if size is not None:
        win.resize(*size)
    win.show()
    qtbot.waitExposed(win)
    return win


def _close(win):
    win.shutdown()
    win.close()


def test_first_run_size_is_the_screen_where_the_screen_is_smaller():
    assert first_run_size(QSize(1920, 1080)) == QSize(1600, 1000)
    assert first_run_size(QSize(1366, 740)) == QSize(1366, 740)
    assert first_run_size(QSize(1280, 1024)) == QSize(1280, 1000)


def test_the_window_fits_a_1280x720_screen_with_the_stop_in_reach(qtbot, tmp_path):
    win = _window(qtbot, tmp_path / "s.ini")
    try:
        hint = win.minimumSizeHint()
        assert hint.width() <= 1280 and hint.height() <= 720, hint
        win.resize(1280, 720)
        qtbot.waitUntil(lambda: (win.width(), win.height()) == (1280, 720), timeout=WAIT_MS)
        for button in (win.estop_bar.stop_button, win.estop_bar.rearm_button, win.transport.stop_button):
            drawn = QRect(button.mapTo(win, QPoint(0, 0)), button.size())
            assert button.isVisible() and win.rect().contains(drawn), (button.text(), drawn)
            assert button.visibleRegion().boundingRect().size() == button.size(), button.text()   # not scrolled away
    finally:
        _close(win)


@pytest.mark.parametrize("screen, reset", [((1366, 768), False), ((1280, 720), False), ((1366, 768), True)])
def test_the_first_run_opens_inside_a_laptop_screen(tmp_path, screen, reset):
    # reset: View > Reset layout right after the first run drew six tab bars for three groups
    # (ghost copies over the skeleton views and the Transport's buttons, taking their clicks).
    config = tmp_path / "screen.json"
    config.write_text(json.dumps({"screens": [{"name": "laptop", "x": 0, "y": 0, "width": screen[0],
                                               "height": screen[1], "logicalDpi": 96, "logicalBaseDpi": 96,
                                               "dpr": 1}]}))
    env = dict(os.environ, QT_QPA_PLATFORM=f"offscreen:configfile={config}", PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, str(REPO / "tests" / "small_screen_driver.py"), str(tmp_path / "s.ini")]
                          + (["--reset"] if reset else []),
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["screen"] == list(screen)
    assert report["size"] == list(screen)                  # 1600x1000 did not fit: the screen's size
    assert all(report["reachable"].values()), report
    assert len(report["tab_groups"]) == 3 and sorted(report["tab_bars_drawn"]) == sorted(report["tab_groups"])
    assert not report["timeline_plot_under_trims"]       # the wrapped note counted: no overlap


def test_each_tab_group_draws_one_tab_bar_on_first_run_reset_and_restart(qtbot, tmp_path):
    path = tmp_path / "s.ini"
    win = _window(qtbot, path, size=(1600, 1000))
    try:
        qtbot.wait(200)
        assert len(tab_groups(win)) == 3
        assert drawn_tab_bars(win) == tab_groups(win)
        # the user rearranges, then View > Reset layout
        win.tabifyDockWidget(win.docks["skeleton"], win.docks["servos"])
        win.addDockWidget(win.dockWidgetArea(win.docks["preview"]), win.docks["errors"])
        qtbot.wait(100)
        win.default_layout()
        qtbot.wait(200)
        assert drawn_tab_bars(win) == tab_groups(win)
        win.save_settings()
    finally:
        _close(win)
    again = _window(qtbot, path)            # the saved layout restored
    try:
        qtbot.wait(200)
        assert len(tab_groups(again)) == 3
        assert drawn_tab_bars(again) == tab_groups(again)
    finally:
        _close(again)


def test_a_reset_right_after_the_first_run_leaves_one_tab_bar_per_group_and_they_switch(qtbot, tmp_path):
    # Six tab bars for three groups after View > Reset layout with nothing rearranged: ghost copies
    # over the skeleton views and the Transport's buttons, which took their clicks.
    from PySide6.QtCore import QPoint, Qt
    from PySide6.QtTest import QTest
    from PySide6.QtWidgets import QTabBar

    win = _window(qtbot, tmp_path / "s.ini", size=(1366, 768))
    try:
        qtbot.wait(1000)                         # the first-run layout settled
        win.reset_layout_action.trigger()
        qtbot.wait(600)                          # the new layout applied, the ghosts drawn (old code)
        assert len(tab_groups(win)) == 3 and drawn_tab_bars(win) == tab_groups(win)
        bar = next(b for b in win.findChildren(QTabBar) if b.isVisible() and "Optimiser" in
                   [b.tabText(i) for i in range(b.count())])
        i = [bar.tabText(k) for k in range(bar.count())].index("Optimiser")
        QTest.mouseClick(bar, Qt.LeftButton, pos=bar.tabRect(i).center())
        qtbot.waitUntil(lambda: win.optimiser.isVisible(), timeout=WAIT_MS)
        spot = win.transport.stop_button
        hit = win.childAt(spot.mapTo(win, QPoint(spot.width() // 2, spot.height() // 2)))
        assert hit is spot, hit                  # no tab bar over the Transport's Stop
    finally:
        _close(win)


def test_the_transport_stop_stays_whole_after_the_window_shrinks_and_grows(qtbot, tmp_path):
    # Shrunk once, the window kept the Transport dock squashed when it grew again (and at the next
    # start): Stop, Hold and Finish showed 13 of their 30 px.
    win = _window(qtbot, tmp_path / "s.ini", size=(1366, 768))
    try:
        qtbot.wait(500)
        for size in ((900, 560), (1366, 768), (1920, 1080)):
            win.resize(*size)
            qtbot.wait(300)
            for button in (win.transport.stop_button, win.transport.hold_button, win.transport.finish_button):
                assert button.visibleRegion().boundingRect().size() == button.size(), (size, button.text())
    finally:
        _close(win)

"""Child process of test_app_small_screen: the control room's first run on a screen of the size given.

    QT_QPA_PLATFORM=offscreen:configfile=SCREEN.json python tests/small_screen_driver.py SETTINGS.ini [--reset]

Prints one JSON line: the window's size, the screen's free area, whether the e-stop's buttons and
the transport's Stop lie inside the window, unscrolled, and the tab groups beside the tab bars drawn.
"""

from __future__ import annotations

import json
import sys
import time

from PySide6.QtCore import QPoint, QRect, QSettings
from PySide6.QtWidgets import QApplication


def tab_groups(win) -> list[frozenset]:
    """The titles of each group of tabbed docks, one entry per group."""
    groups = set()
    for dock in win.docks.values():
        others = win.tabifiedDockWidgets(dock)
        if dock.isVisible() and not dock.isFloating() and others:
            groups.add(frozenset([dock.windowTitle()] + [o.windowTitle() for o in others]))
    return sorted(groups, key=sorted)


def drawn_tab_bars(win) -> list[frozenset]:
    """The tab titles of every tab bar drawn inside the window (a stale one is drawn over a dock)."""
    from PySide6.QtWidgets import QTabBar

    rect = win.rect()
    bars = []
    for bar in win.findChildren(QTabBar):
        if bar.isVisible() and rect.contains(bar.geometry()):
            bars.append(frozenset(bar.tabText(i) for i in range(bar.count())))
    return sorted(bars, key=sorted)


def _motion_with_a_long_note():
    """A library motion whose timeline note wraps over several lines in a laptop's dock."""
    from core.io.library import Motion

    return Motion(name=" ".join(["a motion whose name alone is long enough to wrap the note"] * 2))


def main(settings_path: str, reset: bool = False) -> int:
    app = QApplication(sys.argv[:1])
    from app.main_window import MainWindow
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)
    win = MainWindow(model, QSettings(settings_path, QSettings.IniFormat))
    win.show()
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        app.processEvents()
    if reset:                                   # View > Reset layout, nothing rearranged
        win.reset_layout_action.trigger()
        end = time.monotonic() + 1.6             # past the window's last stale-tab-bar check (1 s)
        while time.monotonic() < end:
            app.processEvents()
    reachable = {}
    for button in (win.estop_bar.stop_button, win.estop_bar.rearm_button, win.transport.stop_button):
        drawn = QRect(button.mapTo(win, QPoint(0, 0)), button.size())
        reachable[button.text()] = (button.isVisible() and win.rect().contains(drawn)
                                    and button.visibleRegion().boundingRect().size() == button.size())
    tl = win.timeline
    win.model.add_motion(_motion_with_a_long_note())
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        app.processEvents()
    trims_top = tl.trim_joint.mapTo(tl, QPoint(0, 0)).y()
    plot_bottom = tl.plot.mapTo(tl, QPoint(0, tl.plot.height())).y()
    free = win.screen().availableGeometry()
    print(json.dumps({"size": [win.width(), win.height()], "screen": [free.width(), free.height()],
                      "reachable": reachable, "tab_groups": [sorted(g) for g in tab_groups(win)],
                      "tab_bars_drawn": [sorted(b) for b in drawn_tab_bars(win)],
                      "timeline_plot_under_trims": plot_bottom > trims_top}))
    win.shutdown()
    win.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], reset="--reset" in sys.argv[2:]))

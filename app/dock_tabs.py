"""Tab bars a QMainWindow leaves drawn after its tab groups were rearranged, found and hidden.

Why this exists: Qt keeps the tab bar of a dock group that is undone and tabbed again (a
*View > Reset layout*, the first-run layout made before the window showed) visible where it was:
"Motion library | Optimiser" twice, one copy over the skeleton views, and "Errors | Show" over the
Transport's buttons, taking their clicks. Neither ``removeDockWidget`` nor ``restoreState``
hides it (Qt 6.12), and Qt offers no call that does, so after a layout change every tab bar of
the window is checked against the tab groups that exist: a bar in use lies along the edge of
its group's dock and shows exactly that group's titles; any other is hidden.
"""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDockWidget, QMainWindow, QTabBar

#: Pixels a bar in use may be off its dock's edge (the dock separator, the style's frame).
EDGE_SLACK_PX = 6


def tab_groups(window: QMainWindow) -> dict[frozenset, list[QDockWidget]]:
    """Each group of tabbed docks (by their titles) and its docks."""
    groups: dict[frozenset, list[QDockWidget]] = {}
    for dock in window.findChildren(QDockWidget):
        others = window.tabifiedDockWidgets(dock)
        if dock.isVisible() and not dock.isFloating() and others:
            titles = frozenset([dock.windowTitle()] + [o.windowTitle() for o in others])
            groups.setdefault(titles, []).append(dock)
    return groups


def _along(bar: QTabBar, dock: QDockWidget) -> bool:
    """``bar`` runs along ``dock``'s top or bottom edge, as wide as it."""
    b, g = bar.geometry(), dock.geometry()
    same_span = abs(b.left() - g.left()) <= EDGE_SLACK_PX and abs(b.width() - g.width()) <= EDGE_SLACK_PX
    at_edge = abs(b.top() - (g.bottom() + 1)) <= EDGE_SLACK_PX or abs((b.bottom() + 1) - g.top()) <= EDGE_SLACK_PX
    return same_span and at_edge


def hide_stale_tab_bars(window: QMainWindow) -> int:
    """Hide the window's tab bars that belong to no tab group now; returns how many were hidden.

    A bar is kept when its titles are a group's and it runs along the edge of one of that
    group's docks (the one shown); one bar per group is kept.
    """
    groups = tab_groups(window)
    kept: set[frozenset] = set()
    hidden = 0
    for bar in window.findChildren(QTabBar, options=Qt.FindDirectChildrenOnly):
        if not bar.isVisible():
            continue
        titles = frozenset(bar.tabText(i) for i in range(bar.count()))
        docks = [d for d in groups.get(titles, []) if d.isVisible() and not d.visibleRegion().isEmpty()]
        if titles in groups and titles not in kept and any(_along(bar, d) for d in docks):
            kept.add(titles)
            continue
        bar.hide()
        hidden += 1
    return hidden

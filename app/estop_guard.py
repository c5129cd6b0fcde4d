"""The e-stop guard: Escape, Space and the STOP button work over every dialog, menu and modal loop.

Why an application-wide event filter, and why the app applies no Qt modality
------------------------------------------------------------------------------
* Keys. A ``QShortcut`` with ``Qt.ApplicationShortcut`` does not fire while a
  modal dialog is open (Qt's shortcut map skips widgets "shadowed by a modal
  dialog"), and a dialog's own Escape handling (reject) ran instead. An event
  filter on the ``QApplication`` sees every key event of every window, dialog
  and popup before any widget does, so it stops first and then lets Escape do
  what the dialog does with it (a message box cancels, a file dialog closes).
* Clicks. For a window blocked by a modal dialog, ``QGuiApplication`` drops
  the mouse event before any filter or widget sees it
  (``QGuiApplicationPrivate::processMouseEvent``: "a modal window is blocking
  this window"); the same holds for window-modal dialogs, whose parent is the
  main window. So no filter can rescue a click on the STOP button behind a
  modal dialog. Instead, the guard takes the modality off every window as it
  is shown (its ``QWindow``'s modality, set in the Show event, before the
  window system maps it) and makes it modal by hand: while a dialog is open,
  user input to any other window is swallowed here, except for the e-stop bar.
  This is plain Qt event handling, the same under ``offscreen``, ``xcb`` and
  any other platform plugin, and it covers dialogs Qt itself opens (a file
  dialog's "replace the file?" question) as well as the app's.
* Native dialogs (a GTK or portal file chooser) are other processes' windows
  whose keys Qt never sees: ``Qt.AA_DontUseNativeDialogs`` keeps every dialog
  a Qt widget.
* Popups (menus, combo box lists) eat the click that closes them; a press
  outside the popup that lands on the STOP button stops too.

Space stops unless a text field (line edit, number field, editable combo box,
text edit) has the keyboard focus, and is then consumed, so it never also
presses the button a dialog has focused.
"""

from __future__ import annotations

import time

import shiboken6
from PySide6.QtCore import QEvent, QObject, Qt, QTimer
from PySide6.QtWidgets import (QAbstractSpinBox, QApplication, QComboBox, QLineEdit, QPlainTextEdit, QTextEdit,
                               QWidget)

#: User input that a hand-made modal dialog keeps from other windows.
_INPUT = {QEvent.MouseButtonPress, QEvent.MouseButtonRelease, QEvent.MouseButtonDblClick, QEvent.Wheel,
          QEvent.KeyPress, QEvent.KeyRelease, QEvent.ShortcutOverride, QEvent.Shortcut, QEvent.ContextMenu,
          QEvent.TouchBegin, QEvent.TouchUpdate, QEvent.TouchEnd, QEvent.TabletPress, QEvent.DragEnter,
          QEvent.DragMove, QEvent.Drop, QEvent.Close}
_KEY_EVENTS = {QEvent.KeyPress, QEvent.ShortcutOverride, QEvent.KeyRelease}
_SHOW, _PRESS = QEvent.Show, QEvent.MouseButtonPress
#: Every event of the application passes the filter (about a thousand a second in the
#: demo): all but these return at the first test. (Looking ``QEvent.X`` up costs
#: microseconds in PySide, so the types are module constants.)
_WATCHED = frozenset(_INPUT | _KEY_EVENTS | {_SHOW})
#: A ShortcutOverride and the KeyPress after it (and the KeyPress offered to each parent
#: widget in turn) are one press: the same key and timestamp within this time.
_SAME_PRESS_S = 0.25
_NOT_SPACE_MODIFIERS = Qt.ControlModifier | Qt.AltModifier | Qt.MetaModifier


def is_text_entry(widget: QObject | None) -> bool:
    """True for a widget that takes typed text (where Space is a character, not a stop)."""
    if isinstance(widget, (QLineEdit, QAbstractSpinBox, QTextEdit, QPlainTextEdit)):
        return not widget.isReadOnly()
    if isinstance(widget, QComboBox):
        return widget.isEditable()
    return False


def _within(obj: QObject | None, root: QObject | None) -> bool:
    """``obj`` is ``root`` or lies under it (QObject parents, across window boundaries)."""
    while obj is not None and root is not None:
        if obj is root:
            return True
        obj = obj.parent()
    return False


def _is_popup(obj: QObject) -> bool:
    if not isinstance(obj, QWidget):
        return False
    window = obj.window()
    return window.windowType() in (Qt.Popup, Qt.ToolTip)


class EStopGuard(QObject):
    """Application-wide e-stop keys and a STOP button no dialog can block.

    Parameters
    ----------
    bar : app.widgets.estop.EmergencyStopBar
        Its ``stop(reason)`` latches the stop; its widgets stay usable while a
        dialog is open (STOP and Re-arm).
    """

    def __init__(self, bar, parent: QObject | None = None):
        super().__init__(parent)
        self._bar = bar
        self._dialogs: list[QWidget] = []       # shown, de-moded windows; the last one has the input
        self._last_press: tuple[int, int, float] | None = None
        self._app: QApplication | None = None

    # --- installing ----------------------------------------------------------------
    def install(self, app: QApplication | None = None) -> None:
        self._app = app or QApplication.instance()
        self._app.setAttribute(Qt.AA_DontUseNativeDialogs, True)
        self._app.installEventFilter(self)

    def uninstall(self) -> None:
        if self._app is not None:
            self._app.removeEventFilter(self)
            self._app = None

    # --- reading ----------------------------------------------------------------------
    def dialogs(self) -> list[QWidget]:
        """The open dialogs (and other would-be modal windows), oldest first."""
        self._dialogs = [d for d in self._dialogs if shiboken6.isValid(d) and d.isVisible()]
        return list(self._dialogs)

    def top_dialog(self) -> QWidget | None:
        """The dialog that has the input now, or None."""
        dialogs = self.dialogs()
        return dialogs[-1] if dialogs else None

    # --- the filter --------------------------------------------------------------------
    def eventFilter(self, obj: QObject, ev: QEvent) -> bool:  # noqa: N802 (Qt's name)
        t = ev.type()
        if t not in _WATCHED:
            return False
        if t in _KEY_EVENTS:
            consumed = self._key(obj, ev)
            if consumed:
                return True
        elif t is _SHOW:
            self._shown(obj)
            return False
        elif t is _PRESS and _is_popup(obj):
            self._popup_press(obj, ev)
            return False
        if t in _INPUT and self._dialogs:
            return self._modal_input(obj, ev)
        return False

    def _key(self, obj: QObject, ev) -> bool:
        """Stop on Escape / Space; True when the event is consumed here."""
        key = ev.key()
        if key == Qt.Key_Escape:
            label, consume = "Escape key", False
        elif key == Qt.Key_Space and not (ev.modifiers() & _NOT_SPACE_MODIFIERS):
            if is_text_entry(obj) or is_text_entry(QApplication.focusWidget()):
                return False
            label, consume = "Space key", True
        else:
            return False
        if ev.type() != QEvent.KeyRelease and not ev.isAutoRepeat():
            press = (int(key), int(ev.timestamp()), time.monotonic())
            last = self._last_press
            if last is None or last[:2] != press[:2] or press[2] - last[2] > _SAME_PRESS_S:
                self._last_press = press
                self._bar.stop(f"operator pressed the {label}")
        if consume:
            ev.accept()   # a ShortcutOverride accepted here keeps any shortcut from firing
        return consume

    def _shown(self, obj: QObject) -> None:
        if not isinstance(obj, QWidget) or not obj.isWindow():
            return
        handle = obj.windowHandle()
        if handle is None or handle.modality() == Qt.NonModal:
            return
        # Before the window system maps it: Qt then blocks no other window (see the module doc).
        handle.setModality(Qt.NonModal)
        if obj not in self._dialogs:
            self._dialogs.append(obj)

    def _modal_input(self, obj: QObject, ev) -> bool:
        top = self.top_dialog()
        if top is None:
            return False
        if not isinstance(obj, QWidget) and not ev.type() == QEvent.Shortcut:
            return False          # the QWindow level: the widget that gets it next is checked
        if _within(obj, top) or _is_popup(obj):
            return False
        if _within(obj, self._bar) and ev.type() != QEvent.Close:
            if ev.type() == QEvent.MouseButtonRelease:
                QTimer.singleShot(0, lambda: self._give_back_focus(top))
            return False
        if ev.type() == QEvent.Close:
            if not ev.spontaneous():
                return False      # the program closes it (quit, tests), not the user
            ev.ignore()
        elif ev.type() == QEvent.ShortcutOverride:
            ev.accept()           # "overridden": no shortcut of the blocked window fires
        elif ev.type() == QEvent.MouseButtonPress:
            self._give_back_focus(top)
        return True

    @staticmethod
    def _give_back_focus(dialog: QWidget) -> None:
        if shiboken6.isValid(dialog) and dialog.isVisible():
            dialog.raise_()
            dialog.activateWindow()

    def _popup_press(self, obj: QWidget, ev) -> None:
        """A press outside an open popup closes the popup; on the STOP button it stops as well."""
        popup = obj.window()
        pos = ev.globalPosition().toPoint()
        if popup.geometry().contains(pos):
            return
        target = QApplication.widgetAt(pos)
        if target is not None and _within(target, self._bar.stop_button):
            self._bar.stop("operator pressed the STOP button")

"""The emergency stop over every dialog the app can open, while a motion plays on servos.

Each dialog is opened for real (they block: the test acts from a timer inside
the dialog's own event loop), then Escape is pressed or the STOP button
clicked, and the engine must latch and the emulated servos torque off, with
the dialog still doing what Escape does there afterwards. Keys and clicks go
through the window-system path (``QTest`` on the ``QWindow``), where Qt's
modal blocking applies: ``QTest`` on a widget hands the event straight to the
widget and would pass even with the stop bar blocked.

The emulated servos run in a child process, their thread in real-time priority
where allowed: in this process, or starved by other load, they answered the
sink's pings too late with both cores busy.
The engine stops with category 0 here (torque off at once) so that each case
takes about a second; the app's category 1 (ramp, hold 1 s, torque off) is
covered in tests/test_app_flows.py.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QEventLoop, QSettings, Qt, QTimer  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402
from PySide6.QtWidgets import QApplication, QDialog, QFileDialog, QInputDialog, QLineEdit, QMessageBox  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from app.model import AppModel  # noqa: E402
from app.widgets.show_dialog import NewShowDialog  # noqa: E402

#: Generous: the suite must pass with both cores busy.
WAIT_MS = 20000
APP_DIR = Path(__file__).resolve().parent.parent / "app"


@pytest.fixture(scope="module")
def robot():
    from core.io.dynamixel.bench import EmulatorProcess

    emu = EmulatorProcess(1, list(range(1, 19)))
    yield emu
    emu.close()


@pytest.fixture(scope="module")
def demo_motion():
    from app.training import train_demo
    from core.optim.fast import FastSettings
    from core.robot import load_profile

    motion, _ = train_demo(load_profile("bioloid"), FastSettings(max_goals=4), 4.0,
                           lambda info: True)
    return motion


@pytest.fixture(scope="module")
def window(qapp, robot, demo_motion, tmp_path_factory):
    from core.playback import engine as engine_module

    class StopCategory0Engine(engine_module.PlaybackEngine):
        def __init__(self, *args, **kwargs):
            kwargs["estop_category"] = 0
            super().__init__(*args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(engine_module, "PlaybackEngine", StopCategory0Engine)
        settings = QSettings(str(tmp_path_factory.mktemp("estop") / "settings.ini"), QSettings.IniFormat)
        model = AppModel("bioloid", preview=False)
        win = MainWindow(model, settings)
        win.resize(1400, 900)
        win.show()
        QTest.qWaitForWindowExposed(win)
        model.add_motion(demo_motion)
        model.connect_servos(robot.device_path)
        _wait(lambda: model.engine is not None and not model.connecting and model.host.port == robot.device_path)
        yield win
        win.shutdown()
        win.close()


def _wait(predicate, timeout_ms: int = WAIT_MS) -> None:
    """Process Qt events until ``predicate()`` (works inside a dialog's event loop too).

    A QEventLoop, not ``QTest.qWait``: PySide's qWait sleeps holding the GIL, which
    starves the servo emulator's thread (its pings then go unanswered).
    """
    deadline = time.monotonic() + timeout_ms / 1000
    while not predicate():
        assert time.monotonic() < deadline, f"timed out after {timeout_ms} ms waiting for {predicate}"
        loop = QEventLoop()
        QTimer.singleShot(10, loop.quit)
        loop.exec()


def _armed_and_playing(win, robot) -> None:
    model = win.model
    if model.estop_latched:
        model.rearm()
        _wait(lambda: not model.estop_latched and not model.engine.state.estop_latched)
        _wait(lambda: all(robot.torque_states().values()))
    model.select(model.library.names()[0])
    model.play_selected(loop=True)
    _wait(lambda: model.engine.state.mode == "play")
    assert all(robot.torque_states().values())


def _open_dialogs() -> list[QDialog]:
    return [w for w in QApplication.topLevelWidgets() if isinstance(w, QDialog) and w.isVisible()]


def _top_dialog() -> QDialog | None:
    """The open dialog no other open dialog was opened from (the one that has the input)."""
    dialogs = _open_dialogs()
    for d in dialogs:
        if not any(other is not d and _opened_from(other, d) for other in dialogs):
            return d
    return None


def _opened_from(widget, ancestor) -> bool:
    while widget is not None:
        if widget is ancestor:
            return True
        widget = widget.parentWidget()
    return False


def _close_dialogs() -> None:
    for w in _open_dialogs():
        w.reject()


def _with_dialog(win, open_dialog, act) -> None:
    """Call ``open_dialog()`` (it blocks in a dialog) and run ``act(dialog)`` inside that dialog's loop."""
    done, errors = [], []
    before = set(map(id, _open_dialogs()))

    def run():
        try:
            _wait(lambda: _top_dialog() is not None and id(_top_dialog()) not in before)
            dialog = _top_dialog()
            QTest.qWaitForWindowExposed(dialog)
            act(dialog)
        except BaseException as exc:   # noqa: BLE001: re-raised below, after the dialog is closed
            errors.append(exc)
            _close_dialogs()
        finally:
            done.append(True)

    QTimer.singleShot(0, run)
    open_dialog()
    _wait(lambda: bool(done))
    if errors:
        raise errors[0]


def _press_escape(win, dialog) -> None:
    QTest.keyClick(dialog.windowHandle(), Qt.Key_Escape)


def _click_stop(win, dialog) -> None:
    button = win.estop_bar.stop_button
    QTest.mouseClick(win.windowHandle(), Qt.LeftButton, Qt.NoModifier, button.mapTo(win, button.rect().center()))


def _stop_in_dialog(win, robot, dialog, how: str) -> None:
    """Stop with ``how`` while ``dialog`` is open; check the latch, torque, and what Escape does after."""
    model = win.model
    latched_when_dialog_closed = []
    dialog.finished.connect(lambda *_: latched_when_dialog_closed.append(model.estop_latched))
    assert not model.estop_latched
    if how == "escape":
        _press_escape(win, dialog)
        assert model.estop_latched and "Escape" in model.estop_reason
    else:
        _click_stop(win, dialog)
        assert model.estop_latched and "STOP button" in model.estop_reason
    _wait(lambda: model.engine.state.estop_latched)
    _wait(lambda: not any(robot.torque_states().values()))
    if how == "stop button":
        assert dialog.isVisible(), "a click on the STOP button must not close the dialog"
        _press_escape(win, dialog)     # the operator then dismisses it as usual
    _wait(lambda: not dialog.isVisible())
    assert latched_when_dialog_closed == [True], "the stop must come before the dialog closes"


def _library_names(win) -> list[str]:
    return win.model.library.names()


# name -> (library dirty?, open the dialog, the dialog's class, check after Escape closed it)
DIALOGS = {
    "unsaved changes (New)": (
        True, lambda win: QTest.mouseClick(win.library.buttons["new"], Qt.LeftButton), QMessageBox,
        lambda win, names: _library_names(win) == names and win.model.dirty),
    "unsaved changes (closing the window)": (
        True, lambda win: win.close(), QMessageBox,
        lambda win, names: win.isVisible() and _library_names(win) == names),
    "Open library": (
        False, lambda win: QTest.mouseClick(win.library.buttons["open"], Qt.LeftButton), QFileDialog,
        lambda win, names: _library_names(win) == names and win.model.library.path is None),
    "Save library as": (
        True, lambda win: QTest.mouseClick(win.library.buttons["save_as"], Qt.LeftButton), QFileDialog,
        lambda win, names: win.model.library.path is None and win.model.dirty),
    "Import recording": (
        True, lambda win: QTest.mouseClick(win.library.buttons["import"], Qt.LeftButton), QFileDialog,
        lambda win, names: _library_names(win) == names),
    "Rename motion": (
        True, lambda win: QTest.mouseClick(win.library.buttons["rename"], Qt.LeftButton), QInputDialog,
        lambda win, names: _library_names(win) == names),
    "Delete motion": (
        True, lambda win: QTest.mouseClick(win.library.buttons["delete"], Qt.LeftButton), QMessageBox,
        lambda win, names: _library_names(win) == names),
    "Import: rig not recognised": (
        True, lambda win: win.library._rig_not_recognised(str(APP_DIR / "rig.bvh"), "  joints found: Hips"),
        QMessageBox, lambda win, names: _library_names(win) == names),
    "Import: joint map file": (
        True, lambda win: win.library.pick_joint_map_file(str(APP_DIR / "rig.bvh")), QFileDialog,
        lambda win, names: _library_names(win) == names),
    "Skeleton file": (
        True, lambda win: QTest.mouseClick(win.skeleton.browse_button, Qt.LeftButton), QFileDialog,
        lambda win, names: win.skeleton.argument_edit.text() == ""),
    "Show panel: soundtrack of a motion": (
        True, lambda win: (win.show_panel.refresh(), win.show_panel.picker.setCurrentIndex(0),
                           QTest.mouseClick(win.show_panel.sound_button, Qt.LeftButton)), QFileDialog,
        lambda win, names: _library_names(win) == names and not win.model.library.sounds),
    "Show panel: New show": (
        True, lambda win: QTest.mouseClick(win.show_panel.new_button, Qt.LeftButton), NewShowDialog,
        lambda win, names: _library_names(win) == names and not win.model.library.shows),
    "Show panel: WAV file output": (
        True, lambda win: win.show_panel.output.setCurrentIndex(win.show_panel.output.findData("wav-ask")),
        QFileDialog, lambda win, names: win.show_panel.shows.output_spec == "none"
        and win.show_panel.output.currentIndex() == 0),
}


@pytest.mark.parametrize("how", ["escape", "stop button"])
@pytest.mark.parametrize("name", list(DIALOGS))
def test_estop_over_each_dialog(window, robot, name, how):
    win, model = window, window.model
    dirty, open_dialog, kind, still_as_before = DIALOGS[name]
    _armed_and_playing(win, robot)
    if dirty:
        model.library.mark_dirty()
    else:
        model.library.dirty = False
    names = _library_names(win)
    seen = []

    def act(dialog):
        seen.append(type(dialog))
        assert isinstance(dialog, kind)
        _stop_in_dialog(win, robot, dialog, how)

    _with_dialog(win, lambda: open_dialog(win), act)
    assert seen == [kind]
    assert still_as_before(win, names), f"Escape in {name!r} did not leave things as they were"
    assert not _open_dialogs()


@pytest.mark.parametrize("how", ["escape", "stop button"])
def test_estop_over_the_file_dialogs_own_replace_question(window, robot, tmp_path, how):
    """A dialog Qt opens itself (Save as on an existing file asks "replace it?"), on top of another."""
    win, model = window, window.model
    _armed_and_playing(win, robot)
    existing = tmp_path / "show.upglib"
    existing.write_bytes(b"keep me")

    def in_file_dialog(file_dialog):
        edit = file_dialog.findChild(QLineEdit, "fileNameEdit")
        edit.setText(str(existing))

        def in_question(question):
            assert isinstance(question, QMessageBox) and len(_open_dialogs()) == 2
            _stop_in_dialog(win, robot, question, how)      # Escape answers "No"

        _with_dialog(win, lambda: QTest.keyClick(edit, Qt.Key_Return), in_question)
        assert file_dialog.isVisible()                      # "No": back in the file dialog
        _press_escape(win, file_dialog)
        _wait(lambda: not file_dialog.isVisible())

    _with_dialog(win, lambda: QTest.mouseClick(win.library.buttons["save_as"], Qt.LeftButton), in_file_dialog)
    assert existing.read_bytes() == b"keep me" and model.library.path is None


@pytest.mark.parametrize("how", ["escape", "stop button"])
def test_estop_over_an_open_menu(qtbot, window, robot, how):
    """A popup (the File menu) eats the click that closes it: on the STOP button that click stops too."""
    win, model = window, window.model
    _armed_and_playing(win, robot)
    menu = win.menuBar().actions()[0].menu()
    menu.popup(win.mapToGlobal(win.rect().center()))      # clear of the STOP button
    _wait(lambda: QApplication.activePopupWidget() is menu)
    if how == "escape":
        QTest.keyClick(menu, Qt.Key_Escape)
    else:
        _click_stop(win, None)
    assert model.estop_latched
    _wait(lambda: model.engine.state.estop_latched)
    _wait(lambda: not any(robot.torque_states().values()))
    _wait(lambda: not menu.isVisible())


def test_dialogs_block_the_rest_of_the_window_but_not_the_stop_bar(qtbot, window, robot):
    """The hand-made modality: while a dialog is open, other buttons and shortcuts do nothing."""
    win, model = window, window.model
    _armed_and_playing(win, robot)
    model.library.dirty = False
    before = model.library

    def act(dialog):
        new = win.library.buttons["new"]
        QTest.mouseClick(win.windowHandle(), Qt.LeftButton, Qt.NoModifier, new.mapTo(win, new.rect().center()))
        QTest.keyClick(win.windowHandle(), Qt.Key_N, Qt.ControlModifier)      # File > New
        assert model.library is before and dialog.isVisible() and _open_dialogs() == [dialog]
        assert not model.estop_latched
        _stop_in_dialog(win, robot, dialog, "stop button")

    _with_dialog(win, lambda: QTest.mouseClick(win.library.buttons["open"], Qt.LeftButton), act)
    assert model.library is before


def test_every_dialog_call_in_the_app_is_covered():
    """A new dialog in app/ must be added to DIALOGS above (and so be tested with the e-stop)."""
    import re

    calls = []
    for path in sorted(APP_DIR.rglob("*.py")):
        for line in path.read_text().splitlines():
            for m in re.finditer(r"\b(QMessageBox\.(?:question|warning|critical|information|about)|"
                                 r"QFileDialog\.get\w+|QInputDialog\.get\w+|QDialog\(|\.exec\(\))", line):
                calls.append((path.relative_to(APP_DIR).as_posix(), m.group(1)))
    # library_panel: the unsaved-changes question and its Save-as, Open, Save as, Import,
    # Rename, Delete, the unknown-rig question and its joint-map file; skeleton_view: Browse; show_panel: a motion's
    # soundtrack, New show (show_dialog) and the WAV file output; __main__: the application's own event loop.
    assert sorted(calls) == sorted([
        ("__main__.py", ".exec()"), ("__main__.py", ".exec()"),
        ("widgets/library_panel.py", "QMessageBox.question"), ("widgets/library_panel.py", "QFileDialog.getSaveFileName"),
        ("widgets/library_panel.py", "QFileDialog.getOpenFileName"), ("widgets/library_panel.py", "QFileDialog.getSaveFileName"),
        ("widgets/library_panel.py", "QFileDialog.getOpenFileName"), ("widgets/library_panel.py", "QInputDialog.getText"),
        ("widgets/library_panel.py", "QMessageBox.question"),
        ("widgets/library_panel.py", ".exec()"), ("widgets/library_panel.py", "QFileDialog.getOpenFileName"),
        ("widgets/skeleton_view.py", "QFileDialog.getOpenFileName"),
        ("widgets/show_panel.py", "QFileDialog.getOpenFileName"), ("widgets/show_panel.py", "QFileDialog.getSaveFileName"),
        ("widgets/show_panel.py", ".exec()"),
    ]), "a dialog was added or removed in app/: add it to DIALOGS in this file"


def test_space_over_a_dialog_stops_without_pressing_its_button_and_types_in_its_fields(window, robot):
    """Space on the unsaved-changes question's focused Save button stops and saves nothing;
    Space in the file dialog's name field is a character."""
    win, model = window, window.model
    _armed_and_playing(win, robot)
    model.library.mark_dirty()

    def in_question(question):
        save = question.button(QMessageBox.Save)
        save.setFocus()
        QTest.keyClick(question.windowHandle(), Qt.Key_Space)
        assert model.estop_latched and "Space" in model.estop_reason
        _wait(lambda: model.engine.state.estop_latched)
        assert question.isVisible(), "Space pressed the dialog's button"
        _press_escape(win, question)

    _with_dialog(win, lambda: QTest.mouseClick(win.library.buttons["new"], Qt.LeftButton), in_question)
    assert model.dirty and model.library.path is None

    _armed_and_playing(win, robot)

    def in_file_dialog(file_dialog):
        edit = file_dialog.findChild(QLineEdit, "fileNameEdit")
        edit.setFocus()
        _wait(edit.hasFocus)
        QTest.keyClicks(edit, "a b")
        assert edit.text() == "a b" and not model.estop_latched
        _press_escape(win, file_dialog)          # Escape in a text field stops too
        assert model.estop_latched and "Escape" in model.estop_reason

    _with_dialog(win, lambda: QTest.mouseClick(win.library.buttons["save_as"], Qt.LeftButton), in_file_dialog)
    assert model.library.path is None


def test_escape_in_a_text_field_of_the_window_stops(window, robot):
    win, model = window, window.model
    _armed_and_playing(win, robot)
    win.activateWindow()
    edit = win.skeleton.argument_edit
    edit.setFocus()
    _wait(edit.hasFocus)
    QTest.keyClicks(edit, "x y")
    assert edit.text() == "x y" and not model.estop_latched
    QTest.keyClick(win.windowHandle(), Qt.Key_Escape)       # to the focused field, through the window
    assert model.estop_latched and "Escape" in model.estop_reason
    _wait(lambda: not any(robot.torque_states().values()))
    assert edit.text() == "x y"
    edit.clear()


def test_the_stop_reaches_the_engine_while_the_gui_thread_is_busy(window, robot):
    """The stop is a command on the engine's own queue (it wakes the engine thread): the
    GUI thread can be busy right after the press and the servos still torque off."""
    win, model = window, window.model
    _armed_and_playing(win, robot)
    QTest.keyClick(win.windowHandle(), Qt.Key_Escape)
    deadline = time.monotonic() + WAIT_MS / 1000
    # Busy: no Qt event is processed from here on until the servos are off.
    while any(robot.torque_states().values()):
        assert time.monotonic() < deadline, "the stop waited for the GUI thread"
        time.sleep(0.005)
    assert model.engine.state.estop_latched


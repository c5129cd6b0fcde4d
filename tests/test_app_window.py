"""The main window without hardware: e-stop bar and shortcuts, settings, unsaved-changes
protection, the comparison table, the error panel, and ``python -m app --screenshot``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings, Qt  # noqa: E402
from PySide6.QtWidgets import QFileDialog, QInputDialog, QMessageBox  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from app.model import AppModel  # noqa: E402
from core.io.library import Library, Motion  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
#: Generous waits (they end on the event): the suite must pass with both cores busy.
WAIT_MS = 30000
#: A training run: a child process at nice +10 (app/training_process.py), starved under load.
TRAIN_MS = 480000


def _window(qtbot, settings_path: Path) -> MainWindow:
    model = AppModel("bioloid", preview=False)   # no engine started: nothing here needs one
    win = MainWindow(model, QSettings(str(settings_path), QSettings.IniFormat))
    # Not qtbot.addWidget: its teardown closes the window before our fixture runs, and a
    # dirty library would then open the (modal) unsaved-changes question.
    win.show()
    return win


@pytest.fixture
def window(qtbot, tmp_path):
    win = _window(qtbot, tmp_path / "settings.ini")
    yield win
    win.shutdown()
    win.close()


def _demo_motion(name: str = "wave") -> Motion:
    from core.capture.pipeline import clip_to_angles
    from core.demo import DemoPerformer

    clip = DemoPerformer(seconds=3.0).clip()
    return Motion(name=name, recording=clip, trajectories={"human": clip_to_angles(clip)})


def test_estop_bar_cannot_be_hidden_moved_or_closed(window):
    tb = window.estop_toolbar
    assert tb.isVisible() and not tb.isMovable() and not tb.isFloatable()
    assert not tb.toggleViewAction().isVisible()
    assert window.contextMenuPolicy() == Qt.PreventContextMenu
    assert window.estop_bar.stop_button.minimumHeight() >= 60
    for dock in window.docks.values():   # closing every panel leaves the e-stop bar
        dock.close()
    assert tb.isVisible() and window.estop_bar.stop_button.isVisible()


def test_space_stops_unless_typing_and_stays_latched_until_rearm(qtbot, window):
    model = window.model
    edit = window.skeleton.argument_edit
    edit.setFocus()
    qtbot.keyClicks(edit, "a b")
    assert edit.text() == "a b" and not model.estop_latched   # Space typed into the field
    window.docks["optimiser"].raise_()
    spin = window.optimiser.forms["fast"].editors["max_goals"]
    spin.setFocus()
    qtbot.waitUntil(spin.hasFocus, timeout=WAIT_MS)
    qtbot.keyClick(spin, Qt.Key_Space)
    assert not model.estop_latched                             # nor into a number field
    button = window.library.buttons["new"]
    button.setFocus()
    qtbot.keyClick(button, Qt.Key_Space)
    assert model.estop_latched and "Space" in model.estop_reason
    assert "Space" in window.estop_bar.state_label.text()
    qtbot.keyClick(window.plots, Qt.Key_Escape)       # a second stop keeps the first reason
    assert "Space" in model.estop_reason
    qtbot.wait(300)
    assert model.estop_latched                         # latched: nothing releases it by itself
    with qtbot.waitSignal(model.safetyChanged, timeout=WAIT_MS):
        qtbot.mouseClick(window.estop_bar.rearm_button, Qt.LeftButton)
    assert not model.estop_latched and not window.estop_bar.rearm_button.isEnabled()


def test_stop_button_click_latches(qtbot, window):
    qtbot.mouseClick(window.estop_bar.stop_button, Qt.LeftButton)
    assert window.model.estop_latched and "STOP button" in window.model.estop_reason


def test_a_stop_while_the_engine_is_rebuilt_reaches_the_new_engine(qtbot):
    """Changing the port rebuilds the engine; a press in between (no engine to send it to)
    must still latch the new one, whenever the host looked at the app's latch."""
    model = AppModel("bioloid", preview=False)
    try:
        model.connect_servos(None)
        qtbot.waitUntil(lambda: model.engine is not None and not model.connecting, timeout=WAIT_MS)
        # The race: the host asked the app's latch before the press.
        model.host.estop_reason_on_start = lambda: None
        model.connect_servos(None)
        model.emergency_stop("operator pressed the Escape key")
        qtbot.waitUntil(lambda: not model.connecting, timeout=WAIT_MS)
        qtbot.waitUntil(lambda: model.engine.state.estop_latched, timeout=WAIT_MS)
        assert model.engine.state.estop_reason == "operator pressed the Escape key"
        with pytest.raises(Exception):
            model.engine.play(object()).result(WAIT_MS / 1000)   # refused while latched
    finally:
        model.shutdown()


def test_layout_port_and_library_are_remembered(qtbot, tmp_path):
    settings_path = tmp_path / "settings.ini"
    lib_path = tmp_path / "remember.upglib"
    Library([_demo_motion()]).save(lib_path)
    win = _window(qtbot, settings_path)
    win.docks["errors"].setFloating(True)
    win.docks["servos"].hide()
    win.model.open_library(lib_path)
    win.model.port_wanted = "/dev/ttyUSB7"
    win.shutdown()
    win.close()
    s = QSettings(str(settings_path), QSettings.IniFormat)
    assert s.value("servo/port") == "/dev/ttyUSB7"
    assert s.value("library/last") == str(lib_path)
    assert s.value("robot/profile") == "bioloid"
    assert len(bytes(s.value("window/geometry"))) > 0 and len(bytes(s.value("window/state"))) > 0
    again = _window(qtbot, settings_path)
    try:
        # (The exact size cannot be checked offscreen: Qt clamps restored geometry to the
        # 800x800 virtual screen.) The dock layout comes back as it was left.
        assert again.docks["errors"].isFloating()
        assert not again.docks["servos"].isVisible() and again.docks["preview"].isVisible()
        assert again.servos.port_combo.currentText() == "/dev/ttyUSB7"
        assert again.estop_toolbar.isVisible()
    finally:
        again.shutdown()
        again.close()


def test_unsaved_changes_are_protected(qtbot, window, tmp_path, monkeypatch):
    model = window.model
    model.add_motion(_demo_motion())
    assert model.dirty and window.windowTitle().endswith("*")
    monkeypatch.setattr(QInputDialog, "getText", lambda *a, **k: ("renamed", True))
    qtbot.mouseClick(window.library.buttons["rename"], Qt.LeftButton)
    assert model.library.names() == ["renamed"] and model.selected == "renamed"
    opened = []
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a, **k: opened.append(1) or ("", ""))
    # Cancel: nothing happens, no file dialog.
    monkeypatch.setattr(QMessageBox, "question", lambda *a, **k: QMessageBox.Cancel)
    qtbot.mouseClick(window.library.buttons["open"], Qt.LeftButton)
    qtbot.mouseClick(window.library.buttons["new"], Qt.LeftButton)
    assert not opened and model.library.names() == ["renamed"]
    # Closing the window asks too; Cancel keeps it open.
    window.close()
    assert window.isVisible()
    # Save: goes through Save as for a new library, then the new library replaces it.
    target = tmp_path / "kept.upglib"
    monkeypatch.setattr(QMessageBox, "question", lambda *a, **k: QMessageBox.Save)
    monkeypatch.setattr(QFileDialog, "getSaveFileName", lambda *a, **k: (str(target), ""))
    qtbot.mouseClick(window.library.buttons["new"], Qt.LeftButton)
    assert Library.load(target).names() == ["renamed"]
    assert len(model.library) == 0 and not model.dirty
    # Delete asks, then removes.
    model.add_motion(_demo_motion("gone"))
    monkeypatch.setattr(QMessageBox, "question", lambda *a, **k: QMessageBox.Yes)
    qtbot.mouseClick(window.library.buttons["delete"], Qt.LeftButton)
    assert len(model.library) == 0 and model.selected is None


@pytest.mark.timeout(900)
def test_comparison_fills_the_table_and_errors_reach_the_panel(qtbot, window):
    model = window.model
    opt = window.optimiser
    # Training with nothing selected is an error shown in the status bar and the error panel.
    with qtbot.waitSignal(model.errorRaised, timeout=WAIT_MS):
        qtbot.mouseClick(opt.train_button, Qt.LeftButton)
    assert window.errors.list.count() == 1 and "select or record" in window.statusBar().currentMessage()
    model.add_motion(_demo_motion())
    opt.forms["fast"].set_field("max_goals", 6)
    opt.forms["pso"].set_field("budget", 60)
    opt.forms["pso"].set_field("population", 10)
    opt.set_checked(["fast", "pso"])
    with qtbot.waitSignal(model.trainingEnded, timeout=TRAIN_MS):
        qtbot.mouseClick(opt.compare_button, Qt.LeftButton)
        assert not opt.compare_button.isEnabled()
    assert opt.table.rowCount() == 2
    assert [opt.table.item(r, 0).text() for r in range(2)] == ["fast (least squares)", "PSO"]
    for r in range(2):
        assert 0.0 <= float(opt.table.item(r, 1).text()) <= 100.0
        assert float(opt.table.item(r, 4).text()) > 0.0
    assert float(opt.table.item(0, 2).text()) < float(opt.table.item(1, 2).text())  # fast beats 60 rollouts
    assert opt.compare_button.isEnabled()


@pytest.mark.timeout(900)
def test_training_can_be_cancelled(qtbot, window):
    model = window.model
    model.add_motion(_demo_motion())
    window.optimiser.set_method("pso")
    window.optimiser.forms["pso"].set_field("budget", 10_000_000)
    with qtbot.waitSignal(model.trainingProgress, timeout=TRAIN_MS):
        qtbot.mouseClick(window.optimiser.train_button, Qt.LeftButton)
    assert window.training.cancel_button.isEnabled()
    with qtbot.waitSignal(model.trainingEnded, timeout=30000):
        qtbot.mouseClick(window.training.cancel_button, Qt.LeftButton)
    assert model.library.get("wave").model is None          # a cancelled run changes nothing
    assert not window.training.cancel_button.isEnabled() and window.optimiser.train_button.isEnabled()
    qtbot.waitUntil(lambda: "cancelled" in window.statusBar().currentMessage(), timeout=WAIT_MS)


@pytest.mark.timeout(900)
def test_a_motion_renamed_while_it_trains_gets_the_result_and_a_deleted_one_is_said(qtbot, window):
    # The result used to be stored by the name the motion had when training began: renamed in
    # the meantime, the motion kept its old model while the status bar said it was trained.
    model = window.model
    model.add_motion(_demo_motion())
    window.optimiser.set_method("fast")
    with qtbot.waitSignal(model.trainingEnded, timeout=TRAIN_MS):
        qtbot.mouseClick(window.optimiser.train_button, Qt.LeftButton)
        assert model.rename_motion("wave", "wave 2")   # the result comes back on this thread, later
    assert model.library.get("wave 2").model is not None
    assert "'wave 2'" in window.statusBar().currentMessage()
    model.add_motion(_demo_motion("gone"))
    model.select("gone")
    with qtbot.waitSignal(model.trainingEnded, timeout=TRAIN_MS):
        qtbot.mouseClick(window.optimiser.train_button, Qt.LeftButton)
        model.delete_motion("gone")
    assert "gone" not in model.library
    assert any("'gone' was deleted while it trained" in e.message for e in model.errors.entries)


def test_import_a_real_recording_from_the_gui(qtbot, window, msr_files, monkeypatch):
    model = window.model
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a, **k: (str(msr_files[0]), ""))
    with qtbot.waitSignal(model.libraryChanged, timeout=30000):
        qtbot.mouseClick(window.library.buttons["import"], Qt.LeftButton)
    name = msr_files[0].name.replace("_skeleton3D.txt", "")
    assert model.library.names() == [name] and model.selected == name
    motion = model.library.get(name)
    assert motion.recording.n_frames > 10
    assert motion.trajectories["robot"].joints == model.profile.joint_names
    assert window.library.table.item(0, 0).text() == name


def test_screenshot_command_writes_a_png(tmp_path):
    out = tmp_path / "shot.png"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "app", "--settings", str(tmp_path / "s.ini"), "--port", "none",
                           "--no-demo-motion", "--screenshot", str(out), "--after", "2", "--size", "1200x800"],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    from PySide6.QtGui import QImage

    img = QImage(str(out))
    assert img.width() >= 1200 and img.height() >= 800


def test_a_library_path_that_does_not_exist_is_reported_not_opened_as_empty(qtbot, tmp_path):
    from app.__main__ import build_parser, create_window

    missing = tmp_path / "typo.upglib"
    args = build_parser().parse_args(["--library", str(missing), "--port", "none", "--no-demo-motion"])
    model, win = create_window(args, QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat))
    try:
        messages = [e.message for e in model.errors.entries]
        assert any(f"--library {missing}: no such file" in m for m in messages), messages
        assert len(model.library) == 0 and not missing.exists()
    finally:
        win.shutdown()
        win.close()


def test_bad_start_up_arguments_are_error_lines_and_a_lost_profile_a_fallback(qtbot, tmp_path, capsys):
    from app.__main__ import build_parser, create_window, main

    assert main(["--robot", "typo", "--port", "none", "--no-demo-motion", "--settings", str(tmp_path / "a.ini"),
                 "--screenshot", str(tmp_path / "x.png")]) == 2
    assert "error: unknown robot 'typo'" in capsys.readouterr().err
    assert main(["--train", "nonsense", "--port", "none", "--settings", str(tmp_path / "a.ini"),
                 "--screenshot", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "error: --train 'nonsense': learners are " in err and "enac" in err and "fast" in err
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--size", "abc"])
    assert "expected WIDTHxHEIGHT" in capsys.readouterr().err
    # a remembered profile file that is gone: the control room still starts, on the Bioloid, and says so
    settings = QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat)
    settings.setValue("robot/profile", str(tmp_path / "moved_away.toml"))
    model, win = create_window(build_parser().parse_args(["--port", "none", "--no-demo-motion"]), settings)
    try:
        assert model.profile.name == "bioloid"
        assert any("remembered robot profile cannot be loaded" in e.message for e in model.errors.entries)
    finally:
        win.shutdown()
        win.close()


def test_a_damaged_settings_file_gives_the_defaults_not_a_crash(qtbot, tmp_path):
    # hand-edited or damaged: text where Qt saved bytes, words where numbers were
    ini = tmp_path / "damaged.ini"
    ini.write_text("[window]\ngeometry=garbage\nstate=notbytes\n[transport]\ntempo=fast\namplitude=nan\n"
                   "offset\\r_elbow=x\n[learner]\nmethod=nonsense\n[game]\nhigh_scores=not json\n")
    win = _window(qtbot, ini)
    try:
        assert win.estop_toolbar.isVisible() and win.docks["preview"].isVisible()     # the default layout
        from app.widgets.transport import SLIDERS

        assert win.transport.sliders["tempo"].value() == SLIDERS["tempo"][2]          # the default tempo
        assert all(o == 0.0 for o in win.transport.offsets)
    finally:
        win.shutdown()
        win.close()


def test_a_profile_given_by_path_is_remembered_and_a_lost_one_never_drives_the_remembered_port(tmp_path, monkeypatch):
    # Saved by name, a profile given by path came back as "unknown robot" and the control room drove
    # that robot's servos with the Bioloid's calibration.
    from app.__main__ import build_parser, create_window
    from app.model import AppModel

    custom = tmp_path / "myrobot.toml"
    custom.write_text((REPO / "resources" / "robots" / "bioloid.toml").read_text()
                      .replace('name = "bioloid"', 'name = "myrobot"', 1))
    ports = []
    monkeypatch.setattr(AppModel, "start_demo", lambda self, port=None, source="demo", then=None, argument="":
                        ports.append(port))
    settings = QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat)
    model, win = create_window(build_parser().parse_args(["--robot", str(custom), "--port", "none",
                                                          "--no-demo-motion"]), settings)
    try:
        assert model.profile.name == "myrobot"
        win.save_settings()
    finally:
        win.shutdown()
        win.close()
    assert settings.value("robot/profile") == str(custom.resolve())
    settings.setValue("servo/port", "/dev/ttyUSB7")
    model, win = create_window(build_parser().parse_args(["--no-demo-motion"]), settings)   # a restart
    try:
        assert model.profile.name == "myrobot" and ports[-1] == "/dev/ttyUSB7"
    finally:
        win.shutdown()
        win.close()
    custom.unlink()                                       # the file moved away: bioloid, and not that port
    model, win = create_window(build_parser().parse_args(["--no-demo-motion"]), settings)
    try:
        assert model.profile.name == "bioloid" and ports[-1] == "emulator"
        assert any("servos of the remembered port are not connected" in e.message for e in model.errors.entries)
    finally:
        win.shutdown()
        win.close()

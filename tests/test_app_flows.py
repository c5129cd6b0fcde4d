"""End-to-end flows of the control room, driven through its widgets (pytest-qt, offscreen).

One window runs the real core: the demo performer, the playback engine with the
MuJoCo preview, and a servo emulator on a pty (started here, the "robot"), so
the test can check what the servos themselves report. Modal dialogs are
monkeypatched so nothing blocks.
"""

from __future__ import annotations


import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings, Qt  # noqa: E402
from PySide6.QtWidgets import QFileDialog, QMessageBox  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from app.model import AppModel  # noqa: E402
from core.io.dynamixel.emulator import ServoEmulator  # noqa: E402
from core.io.library import Library  # noqa: E402


@pytest.fixture
def robot():
    emu = ServoEmulator(protocol=1).start()
    yield emu
    emu.stop()


@pytest.fixture
def window(qtbot, tmp_path, robot):
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat)
    model = AppModel("bioloid")
    win = MainWindow(model, settings)
    # Not qtbot.addWidget: its teardown closes the window before our fixture runs, and a
    # dirty library would then open the (modal) unsaved-changes question.
    win.show()
    model.start_demo(port=None)   # demo source + preview; servos connected below, through the panel
    qtbot.waitUntil(lambda: model.engine is not None and not model.connecting, timeout=30000)
    yield win
    win.shutdown()
    win.close()


def _servo_readings(win) -> dict[int, dict]:
    return win.servos.servo_rows()


def test_record_train_play_estop_rearm_save_reopen(qtbot, window, robot, tmp_path, monkeypatch):
    win, model = window, window.model

    # --- connect the "robot" through the servo panel ------------------------------------
    win.servos.set_port(robot.device_path)
    with qtbot.waitSignal(model.engineChanged, timeout=30000):
        qtbot.mouseClick(win.servos.connect_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: not model.connecting and model.host.port == robot.device_path, timeout=30000)
    qtbot.waitUntil(lambda: len(_servo_readings(win)) == 18, timeout=15000)
    assert all(r["answered"] for r in _servo_readings(win).values())
    assert not model.estop_latched

    # --- record a take from the demo source ----------------------------------------------
    qtbot.waitUntil(lambda: model.feed.latest() is not None, timeout=10000)
    qtbot.mouseClick(win.transport.record_button, Qt.LeftButton)
    assert model.feed.recording
    qtbot.wait(3500)
    with qtbot.waitSignal(model.libraryChanged, timeout=30000):
        qtbot.mouseClick(win.transport.record_button, Qt.LeftButton)
    assert model.library.names() == ["take 1"] and model.selected == "take 1"
    take = model.library.get("take 1")
    assert take.recording is not None and take.recording.n_frames >= 60
    assert take.trajectories["robot"].joints == model.profile.joint_names

    # --- train with two optimisers, settings from the forms -----------------------------------
    opt = win.optimiser
    opt.set_method("fast")
    opt.forms["fast"].set_field("max_goals", 8)
    with qtbot.waitSignal(model.trainingFinished, timeout=90000) as fast_done:
        qtbot.mouseClick(win.transport.train_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: not model.is_training, timeout=10000)
    assert fast_done.args[0].optimizer == "fast"
    assert win.training.losses, "the loss curve got no progress"
    assert take.model is not None and take.optimiser == "fast"
    fast_error = take.metrics["nrmse_mean"]
    assert fast_error < 15.0

    opt.set_method("enac")
    opt.forms["enac"].set_field("iterations", 3)
    opt.forms["enac"].set_field("episodes", 4)
    with qtbot.waitSignal(model.trainingFinished, timeout=90000) as enac_done:
        qtbot.mouseClick(opt.train_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: not model.is_training, timeout=10000)
    assert enac_done.args[0].optimizer == "enac" and take.optimiser == "enac"
    assert take.model.meta["optimizer"] == "enac"
    assert model.dirty and win.library.table.item(0, 2).text() == "enac"

    # --- play on the preview and on the servos ------------------------------------------------------
    before = robot.register(2, "goal_position")
    qtbot.mouseClick(win.transport.loop_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.mode == "play", timeout=10000)
    qtbot.wait(1500)
    st = model.engine.state
    assert st.motion == "take 1" and not st.estop_latched
    goals = {sid: robot.register(sid, "goal_position") for sid in (1, 2, 5, 6)}
    assert any(g != before for g in goals.values()), "no goal reached the servo bus"
    frames_before = win.preview.frames_shown
    qtbot.waitUntil(lambda: win.preview.frames_shown > frames_before, timeout=10000)
    assert win.preview.image_label.pixmap() is not None and not win.preview.image_label.pixmap().isNull()
    t, data = model.telemetry.window()
    assert np.isfinite(data[2, -10:, 0]).all()      # commanded angles are plotted
    # The amplitude slider acts live.
    win.transport.sliders["amplitude"].setValue(50)
    qtbot.waitUntil(lambda: abs(model.engine.state.amplitude - 0.5) < 1e-9, timeout=5000)

    # --- emergency stop from the keyboard: latched, servos report torque off ---------------------------
    win.activateWindow()
    qtbot.keyClick(win.plots, Qt.Key_Escape)
    assert model.estop_latched and "Escape" in model.estop_reason
    assert "STOPPED" in win.estop_bar.state_label.text() and win.estop_bar.rearm_button.isEnabled()
    qtbot.waitUntil(lambda: model.engine.state.estop_latched, timeout=5000)
    qtbot.waitUntil(lambda: not any(robot.torque_states().values()), timeout=10000)
    # Play is refused while latched, and the refusal is reported.
    with qtbot.waitSignal(model.errorRaised, timeout=5000):
        qtbot.mouseClick(win.transport.loop_button, Qt.LeftButton)
    assert not any(robot.torque_states().values())

    # --- re-arm ------------------------------------------------------------------------------------------
    with qtbot.waitSignal(model.safetyChanged, timeout=10000):
        qtbot.mouseClick(win.estop_bar.rearm_button, Qt.LeftButton)
    assert not model.estop_latched and "ARMED" in win.estop_bar.state_label.text()
    qtbot.waitUntil(lambda: model.engine.state.mode == "hold", timeout=5000)
    qtbot.waitUntil(lambda: all(robot.torque_states().values()), timeout=10000)

    # --- mirror the live skeleton, then stop to rest ------------------------------------------------------
    qtbot.mouseClick(win.transport.mirror_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.mode == "mirror", timeout=5000)
    qtbot.waitUntil(lambda: model.engine.state.watchdog == "ok", timeout=5000)
    qtbot.mouseClick(win.transport.stop_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.mode in ("stopping", "hold"), timeout=5000)

    # --- blend to the next trained motion while looping --------------------------------------------------
    model.library.duplicate("take 1", "take 2")
    model.libraryChanged.emit()
    model.select("take 1")
    qtbot.mouseClick(win.transport.loop_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.motion == "take 1", timeout=5000)
    qtbot.mouseClick(win.transport.blend_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.motion == "take 2", timeout=5000)
    assert model.selected == "take 2" and model.engine.state.mode == "play" and model.engine.state.loop
    model.delete_motion("take 2")
    model.select("take 1")

    # --- save the library and reopen it --------------------------------------------------------------------
    path = tmp_path / "show.upglib"
    monkeypatch.setattr(QFileDialog, "getSaveFileName", lambda *a, **k: (str(path), ""))
    qtbot.mouseClick(win.library.buttons["save"], Qt.LeftButton)
    assert path.exists() and not model.dirty
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a, **k: (str(path), ""))
    asked = []
    monkeypatch.setattr(QMessageBox, "question", lambda *a, **k: asked.append(a) or QMessageBox.Cancel)
    old_library = model.library
    qtbot.mouseClick(win.library.buttons["open"], Qt.LeftButton)
    assert not asked, "a clean library must not ask about unsaved changes"
    assert model.library is not old_library and model.library.names() == ["take 1"]
    reopened = model.library.get("take 1")
    assert reopened.model is not None and reopened.optimiser == "enac"
    assert reopened.metrics["nrmse_mean"] == pytest.approx(take.metrics["nrmse_mean"])
    assert Library.load(path).names() == ["take 1"]

    # --- a bad file changes nothing and shows an error -----------------------------------------------------
    bad = tmp_path / "broken.upglib"
    bad.write_bytes(b"PK\x03\x04 this is not a motion library")
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a, **k: (str(bad), ""))
    current = model.library
    n_errors = win.errors.list.count()
    with qtbot.waitSignal(model.errorRaised, timeout=5000) as err:
        qtbot.mouseClick(win.library.buttons["open"], Qt.LeftButton)
    assert "broken.upglib" in err.args[0]
    assert model.library is current and model.library.names() == ["take 1"] and model.selected == "take 1"
    assert win.errors.list.count() == n_errors + 1
    assert "broken.upglib" in win.statusBar().currentMessage()

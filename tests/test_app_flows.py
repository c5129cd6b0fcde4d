"""End-to-end flows of the control room, driven through its widgets (pytest-qt, offscreen).

One window runs the real core: the demo performer, the playback engine with the
MuJoCo preview, and a servo emulator on a pty (started here in a child process,
the "robot"), so the test can check what the servos themselves report. Modal dialogs are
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
from core.io.dynamixel.bench import EmulatorProcess  # noqa: E402
from core.io.library import Library  # noqa: E402

#: Generous waits (they end on the event): the suite must pass with both cores busy.
WAIT_MS = 30000
#: A training run: a child process at nice +10 (app/training_process.py), starved under load.
TRAIN_MS = 480000


@pytest.fixture
def robot():
    # In a child process, its thread in real-time priority where allowed: sharing this
    # process's GIL with the GUI, feed and engine, or starved by other load, it answered
    # the sink's start-up pings too late with both cores busy (real servos never do).
    emu = EmulatorProcess(1, list(range(1, 19)))
    yield emu
    emu.close()


@pytest.fixture
def window(qtbot, tmp_path, robot):
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat)
    model = AppModel("bioloid")
    win = MainWindow(model, settings)
    # Not qtbot.addWidget: its teardown closes the window before our fixture runs, and a
    # dirty library would then open the (modal) unsaved-changes question.
    win.show()
    model.start_demo(port=None)   # demo source + preview; servos connected below, through the panel
    qtbot.waitUntil(lambda: model.engine is not None and not model.connecting, timeout=WAIT_MS)
    yield win
    win.shutdown()
    win.close()


def _servo_readings(win) -> dict[int, dict]:
    return win.servos.servo_rows()


def _position(win, sid: int) -> float:
    value = _servo_readings(win).get(sid, {}).get("position_deg")
    return float("nan") if value is None else float(value)


@pytest.mark.timeout(900)
def test_record_train_play_estop_rearm_save_reopen(qtbot, window, robot, tmp_path, monkeypatch):
    win, model = window, window.model

    # --- connect the "robot" through the servo panel ------------------------------------
    win.servos.set_port(robot.device_path)
    with qtbot.waitSignal(model.engineChanged, timeout=WAIT_MS):
        qtbot.mouseClick(win.servos.connect_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: not model.connecting and model.host.port == robot.device_path, timeout=WAIT_MS)
    # Every servo answers its status reads (one read may miss its slot on a loaded machine:
    # that is one row for one refresh, not a missing servo).
    answered: set[int] = set()
    qtbot.waitUntil(lambda: answered.update(sid for sid, r in _servo_readings(win).items() if r["answered"])
                    or len(answered) == 18, timeout=WAIT_MS)
    assert not model.estop_latched

    # --- record a take from the demo source ----------------------------------------------
    # Record once the demo performer has raised its arms (its first 2 s are rest: a take of
    # standing still has nothing to learn, and how soon the feed starts depends on the machine).
    pitch = model.profile.joint_names.index("r_shoulder_pitch")

    def arms_up() -> bool:
        sample = model.feed.latest()
        return sample is not None and bool(sample.robot_deg[pitch] > 25.0)

    qtbot.waitUntil(arms_up, timeout=WAIT_MS)
    qtbot.mouseClick(win.transport.record_button, Qt.LeftButton)
    assert model.feed.recording
    qtbot.waitUntil(lambda: model.feed.recorded_frames() >= 60, timeout=WAIT_MS)   # a take worth training
    with qtbot.waitSignal(model.libraryChanged, timeout=WAIT_MS):
        qtbot.mouseClick(win.transport.record_button, Qt.LeftButton)
    assert model.library.names() == ["take 1"] and model.selected == "take 1"
    take = model.library.get("take 1")
    assert take.recording is not None and take.recording.n_frames >= 60
    assert take.trajectories["robot"].joints == model.profile.joint_names

    # --- train with two optimisers, settings from the forms -----------------------------------
    opt = win.optimiser
    opt.set_method("fast")
    opt.forms["fast"].set_field("max_goals", 8)
    with qtbot.waitSignal(model.trainingFinished, timeout=TRAIN_MS) as fast_done:
        qtbot.mouseClick(win.transport.train_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: not model.is_training, timeout=WAIT_MS)
    assert fast_done.args[0].optimizer == "fast"
    assert win.training.losses, "the loss curve got no progress"
    assert take.model is not None and take.optimiser == "fast"
    fast_error = take.metrics["nrmse_mean"]
    assert fast_error < 15.0

    # (One training run here: each runs in a child process at nice +10, which a loaded machine
    # starves for a minute or more; PSO through its form is trained in test_app_window.py's
    # comparison, eNAC in-process in test_app_feed.py.)
    assert model.dirty and win.library.table.item(0, 2).text() == "fast"

    # --- play on the preview and on the servos ------------------------------------------------------
    before = {sid: _position(win, sid) for sid in (1, 2, 5, 6)}
    qtbot.mouseClick(win.transport.loop_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.mode == "play", timeout=WAIT_MS)
    st = model.engine.state
    assert st.motion == "take 1" and not st.estop_latched
    # Goals reach the servo bus: the emulated servos move (positions read back from them).
    qtbot.waitUntil(lambda: any(abs(_position(win, sid) - p) > 2.0 for sid, p in before.items()),
                    timeout=WAIT_MS)
    frames_before = win.preview.frames_shown
    qtbot.waitUntil(lambda: win.preview.frames_shown > frames_before, timeout=WAIT_MS)
    shown = win.preview.image_view.image()
    assert shown is not None and not shown.isNull() and shown.width() > 0
    t, data = model.telemetry.window()
    assert np.isfinite(data[2, -10:, 0]).all()      # commanded angles are plotted
    # The amplitude slider acts live.
    win.transport.sliders["amplitude"].setValue(50)
    qtbot.waitUntil(lambda: abs(model.engine.state.amplitude - 0.5) < 1e-9, timeout=WAIT_MS)

    # --- emergency stop from the keyboard: latched, servos report torque off ---------------------------
    win.activateWindow()
    qtbot.keyClick(win.plots, Qt.Key_Escape)
    assert model.estop_latched and "Escape" in model.estop_reason
    assert "STOPPED" in win.estop_bar.state_label.text() and win.estop_bar.rearm_button.isEnabled()
    qtbot.waitUntil(lambda: model.engine.state.estop_latched, timeout=WAIT_MS)
    qtbot.waitUntil(lambda: not any(robot.torque_states().values()), timeout=WAIT_MS)
    # Play is refused while latched, and the refusal is reported.
    with qtbot.waitSignal(model.errorRaised, timeout=WAIT_MS):
        qtbot.mouseClick(win.transport.loop_button, Qt.LeftButton)
    assert not any(robot.torque_states().values())

    # --- re-arm ------------------------------------------------------------------------------------------
    with qtbot.waitSignal(model.safetyChanged, timeout=WAIT_MS):
        qtbot.mouseClick(win.estop_bar.rearm_button, Qt.LeftButton)
    assert not model.estop_latched and "ARMED" in win.estop_bar.state_label.text()
    qtbot.waitUntil(lambda: model.engine.state.mode == "hold", timeout=WAIT_MS)
    qtbot.waitUntil(lambda: all(robot.torque_states().values()), timeout=WAIT_MS)

    # --- mirror the live skeleton, then stop to rest ------------------------------------------------------
    qtbot.mouseClick(win.transport.mirror_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.mode == "mirror", timeout=WAIT_MS)
    qtbot.waitUntil(lambda: model.engine.state.watchdog == "ok", timeout=WAIT_MS)
    qtbot.mouseClick(win.transport.stop_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.mode in ("stopping", "hold"), timeout=WAIT_MS)

    # --- blend to the next trained motion while looping --------------------------------------------------
    model.library.duplicate("take 1", "take 2")
    model.libraryChanged.emit()
    model.select("take 1")
    qtbot.mouseClick(win.transport.loop_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.motion == "take 1", timeout=WAIT_MS)
    qtbot.mouseClick(win.transport.blend_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: model.engine.state.motion == "take 2", timeout=WAIT_MS)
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
    assert reopened.model is not None and reopened.optimiser == "fast"
    assert reopened.metrics["nrmse_mean"] == pytest.approx(take.metrics["nrmse_mean"])
    assert Library.load(path).names() == ["take 1"]

    # --- a bad file changes nothing and shows an error -----------------------------------------------------
    bad = tmp_path / "broken.upglib"
    bad.write_bytes(b"PK\x03\x04 this is not a motion library")
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a, **k: (str(bad), ""))
    current = model.library
    n_errors = win.errors.list.count()
    with qtbot.waitSignal(model.errorRaised, timeout=WAIT_MS) as err:
        qtbot.mouseClick(win.library.buttons["open"], Qt.LeftButton)
    assert "broken.upglib" in err.args[0]
    assert model.library is current and model.library.names() == ["take 1"] and model.selected == "take 1"
    assert win.errors.list.count() == n_errors + 1
    assert "broken.upglib" in win.statusBar().currentMessage()

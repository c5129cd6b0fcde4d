"""Ctrl-C, SIGTERM and SIGHUP stop the robot (torque off at once) and close the control room.

By default they ended the process with the servos under torque (SIGINT's KeyboardInterrupt
never reached Python inside Qt's event loop at all).
"""

from __future__ import annotations

import os
import signal

import pytest

pytest.importorskip("pytestqt")

from app.stop_signals import StopSignals  # noqa: E402


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_stops_first_then_closes(qtbot, sig):
    calls = []
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    guard = StopSignals(lambda reason: calls.append(("stop", reason)), lambda: calls.append(("close",)))
    try:
        os.kill(os.getpid(), sig)
        qtbot.waitUntil(lambda: ("close",) in calls, timeout=10000)   # the event loop wakes for it
    finally:
        guard.uninstall()
    name = signal.Signals(sig).name
    assert calls[0][0] == "stop" and calls[0][1].startswith(name) and calls[1] == ("close",)
    assert {s: signal.getsignal(s) for s in before} == before


def test_the_window_latches_with_torque_off_and_closes(qtbot, tmp_path):
    from PySide6.QtCore import QSettings

    from app import stop_signals
    from app.main_window import MainWindow
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)
    win = MainWindow(model, QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat))
    win.show()
    forced = []

    class Engine:       # what the emergency path is given (the engine's own tests cover the bus)
        def force_torque_off(self, reason):
            forced.append(reason)

        def emergency_stop(self, reason):
            pass

    model.host.engine = Engine()
    guard = stop_signals.install(win)
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        qtbot.waitUntil(lambda: not win.isVisible(), timeout=10000)
    finally:
        guard.uninstall()
        model.host.engine = None
        win.shutdown()
    assert forced and forced[0].startswith("SIGTERM")
    assert model.estop_latched and model.estop_reason.startswith("SIGTERM")

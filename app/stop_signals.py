"""SIGINT, SIGTERM and SIGHUP stop the robot before the control room goes.

Their default action ends the process at once (SIGINT: a KeyboardInterrupt that Qt's
event loop never lets Python raise where it helps), and the servos keep their last goals
under torque with nobody in control: Ctrl-C in the terminal that started the app, ``kill``
or a service manager, a closed terminal or SSH session. Here each one latches the
emergency stop with torque off at once (the emergency path, which needs no engine
thread), then closes the window the usual way: unsaved changes are still asked about;
the robot is already safe whatever happens next.

Python runs a signal handler only when the interpreter gets control, and under Qt's
event loop it may not for a long time: the C-level handler writes to a socket
(:func:`signal.set_wakeup_fd`) that a :class:`QSocketNotifier` watches, so the handler
runs within one event-loop turn.
"""

from __future__ import annotations

import signal
import socket
from typing import Callable

from PySide6.QtCore import QObject, QSocketNotifier, QTimer

#: The signals handled, with what each means for the stop's reason.
STOP_SIGNALS = {"SIGINT": "Ctrl-C in the terminal", "SIGTERM": "the process was asked to end",
                "SIGHUP": "the terminal or session closed"}


class StopSignals(QObject):
    """Installed on the GUI thread; ``uninstall()`` restores the previous handlers."""

    def __init__(self, stop: Callable[[str], None], close: Callable[[], None], parent: QObject | None = None):
        super().__init__(parent)
        self._stop, self._close = stop, close
        self._read, self._write = socket.socketpair()
        self._read.setblocking(False)
        self._write.setblocking(False)
        self._notifier = QSocketNotifier(self._read.fileno(), QSocketNotifier.Read, self)
        self._notifier.activated.connect(self._drain)
        self._old_fd = signal.set_wakeup_fd(self._write.fileno())
        self._old: dict[int, object] = {}
        for name in STOP_SIGNALS:
            sig = getattr(signal, name)
            if sig == signal.SIGHUP and signal.getsignal(sig) is signal.SIG_IGN:
                continue        # nohup: the user asked the app to survive a hangup
            self._old[sig] = signal.signal(sig, self._on_signal)
        self.received: list[str] = []

    def _on_signal(self, signum, frame) -> None:
        name = signal.Signals(signum).name
        self.received.append(name)
        self._stop(f"{name} ({STOP_SIGNALS[name]})")
        QTimer.singleShot(0, self._close)

    def _drain(self) -> None:
        try:
            while self._read.recv(64):
                pass
        except BlockingIOError:
            pass

    def uninstall(self) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()
        signal.set_wakeup_fd(self._old_fd)
        self._notifier.setEnabled(False)
        self._read.close()
        self._write.close()


def install(window) -> StopSignals:
    """Handle the stop signals for ``window`` (a :class:`app.main_window.MainWindow`)."""
    model = window.model

    def stop(reason: str) -> None:
        model.emergency_stop(reason)             # the latch and its reason, in the app and the engine
        engine = model.host.engine
        if engine is not None:
            engine.force_torque_off(reason)      # torque off now, not after a category-1 ramp

    return StopSignals(stop, window.close, window)


__all__ = ["STOP_SIGNALS", "StopSignals", "install"]

"""Run long core work off the GUI thread.

A :class:`Worker` runs a callable in a ``QThread``. The callable receives a
``progress(info) -> bool`` callback: the worker forwards ``info`` to the GUI as
a signal (rate-limited, so a fast loop cannot flood the event queue) and
returns False once cancellation was asked for, which core learners treat as
"stop now". Errors raised by the callable reach :attr:`Worker.errored` with the
traceback text; the app model routes every worker's errors to one handler.
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from typing import Any, Callable

from PySide6.QtCore import QObject, QThread, Signal


class Worker(QObject):
    """One piece of background work.

    Signals
    -------
    progressed(object)
        Latest progress info (at most ``max_rate_hz`` per second; the last one always arrives).
    finished(object)
        The callable's return value.
    errored(str, str)
        Short message and traceback.
    cancelled()
        The work stopped because :meth:`cancel` was called.
    """

    progressed = Signal(object)
    finished = Signal(object)
    errored = Signal(str, str)
    cancelled = Signal()

    def __init__(self, fn: Callable[[Callable[[Any], bool]], Any], name: str = "work",
                 max_rate_hz: float = 30.0, parent: QObject | None = None):
        super().__init__(parent)
        self.name = name
        self._fn = fn
        self._cancel = threading.Event()
        self._min_interval = 1.0 / max_rate_hz
        # -inf, not 0: time.monotonic() may start near 0 (a freshly booted machine), and the
        # first info must always be emitted at once.
        self._last_emit = -math.inf
        self._pending: Any = None
        #: "running", then "finished", "cancelled" or "failed" (set before the signal is emitted).
        self.outcome = "running"
        self._thread = QThread()
        self._thread.setObjectName(f"worker:{name}")
        self.moveToThread(self._thread)
        self._thread.started.connect(self._run)

    # --- control (GUI thread) -------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def is_cancelled(self) -> bool:
        return self._cancel.is_set()

    def is_running(self) -> bool:
        return self._thread.isRunning()

    def wait(self, ms: int = 5000) -> bool:
        return self._thread.wait(ms)

    # --- worker thread ---------------------------------------------------------
    def _progress(self, info: Any) -> bool:
        if info is None:
            # A bare cancellation check: it must neither emit nor drop an info waiting for its
            # slot (a show's "item started" was lost that way when a check took the slot).
            return not self._cancel.is_set()
        now = time.monotonic()
        if now - self._last_emit >= self._min_interval:
            self._last_emit = now
            self._pending = None
            self.progressed.emit(info)
        else:
            self._pending = info
        return not self._cancel.is_set()

    def _run(self) -> None:
        try:
            result = self._fn(self._progress)
            if self._pending is not None:
                self.progressed.emit(self._pending)
            if self._cancel.is_set():
                self.outcome = "cancelled"
                self.cancelled.emit()
            else:
                self.outcome = "finished"
                self.finished.emit(result)
        except Exception as exc:  # every error reaches the one handler, never the void
            from core.errors import CancelledError

            if isinstance(exc, CancelledError) or self._cancel.is_set():
                self.outcome = "cancelled"
                self.cancelled.emit()
            else:
                self.outcome = "failed"
                detail = traceback.format_exc()
                child = getattr(exc, "detail", "")  # e.g. a training process's own traceback
                self.errored.emit(f"{self.name}: {exc}", f"{child}\n{detail}" if child else detail)
        finally:
            self._thread.quit()

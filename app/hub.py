"""What every part of the app model shares: the hop to the GUI thread, the one error handler,
status messages, and the background workers.

Threads other than the GUI's reach the model only through :meth:`AppHub.post`
(a queued signal), so all model state changes on the GUI thread alone.
"""

from __future__ import annotations

from typing import Any, Callable

from PySide6.QtCore import QObject, Signal

from app.errors import ErrorLog
from app.workers import Worker


class AppHub(QObject):
    """Signals
    -------
    errorRaised(str, str)
        Message and detail, from any worker or command: the one error handler.
    statusMessage(str)
    """

    errorRaised = Signal(str, str)
    statusMessage = Signal(str)
    _invoke = Signal(object)

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self._invoke.connect(lambda fn: fn())
        self.errors = ErrorLog()
        self.workers: list[Worker] = []
        self._ending: list[Worker] = []

    def post(self, fn: Callable[[], Any]) -> None:
        """Run ``fn`` on the GUI thread (callable from any thread)."""
        self._invoke.emit(fn)

    def report_error(self, message: str, detail: str = "") -> None:
        """The one place errors go: the log, then the banner, status bar and error panel via the signal."""
        self.errors.add(message, detail)
        self.errorRaised.emit(message, detail)

    def watch(self, future, what: str, on_done: Callable[[Any], None] | None = None) -> None:
        """Report a command future's exception (engine thread) on the GUI thread."""
        def done(f):
            exc = f.exception()
            if exc is not None:
                self.post(lambda: self.report_error(f"{what}: {exc}", repr(exc)))
            elif on_done is not None:
                result = f.result()
                self.post(lambda: on_done(result))
        future.add_done_callback(done)

    # --- workers ------------------------------------------------------------------------
    def run_worker(self, fn: Callable[[Callable[[Any], bool]], Any], name: str,
                   on_finished: Callable[[Any], None] | None = None,
                   on_progress: Callable[[Any], None] | None = None,
                   on_end: Callable[[Worker], None] | None = None) -> Worker:
        """Run ``fn(progress)`` in a :class:`Worker`; ``on_finished`` / ``on_end`` run on the GUI thread.

        ``on_end(worker)`` runs once however the work ended (finished, cancelled, failed).
        """
        worker = Worker(fn, name=name)
        worker.errored.connect(lambda m, d: self.post(lambda: self.report_error(m, d)))
        if on_finished is not None:
            worker.finished.connect(lambda result: self.post(lambda: on_finished(result)))
        if on_progress is not None:
            worker.progressed.connect(on_progress)
        worker.cancelled.connect(lambda: self.post(lambda: self.statusMessage.emit(f"{name}: cancelled")))
        for sig in (worker.finished, worker.errored, worker.cancelled):
            # Lambdas run in the emitting (worker) thread: hop to the GUI thread first.
            sig.connect(lambda *_: self.post(lambda: self._forget(worker, on_end)))
        self.workers.append(worker)
        worker.start()
        return worker

    def _forget(self, worker: Worker, on_end: Callable[[Worker], None] | None) -> None:
        if worker in self.workers:
            self.workers.remove(worker)
            # Keep the object until its QThread has really ended (destroying a running QThread aborts).
            self._ending = [w for w in self._ending if w.is_running()] + [worker]
            if on_end is not None:
                on_end(worker)

    def wait_workers(self, ms: int = 5000) -> None:
        for w in list(self.workers) + list(self._ending):
            w.wait(ms)

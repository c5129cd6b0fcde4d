"""Training jobs in one long-lived, lower-priority child process, driven from a worker thread.

Why a process: learners are CPU-bound Python and numpy; in a thread they hold
the GIL so much that the GUI thread (which paints pyqtgraph items in Python)
got a fraction of it and redrew at 8 per second with 80 ms stalls. A child
process has its own interpreter.

Why one that stays (:class:`TrainingProcess`): a new child per job spent 1.5-8 s
starting an interpreter and importing numpy, scipy, numba and the learners
before a fast-learner job of about 20 ms could begin (issue 16). The warm
child is spawned once (at nice +:data:`CHILD_NICE`, set by the parent right
after the start), imports everything and trains a tiny clip once (so compiled
kernels are ready), then waits for jobs on a pipe. A job is one message in,
progress messages and one result out.

Cancel: an Event shared with the child; its progress callback checks it once
per learner iteration (the learner then raises ``CancelledError``), so the
child stops within one iteration and stays warm. A child that does not answer
within :data:`CANCEL_GRACE_S` is terminated and a fresh one is spawned for the
next job. The worker thread that drives a job stays the unit the app sees
(progress, cancel, errors). No Qt in the child.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
import traceback
from typing import Any, Callable

from core.errors import CancelledError, UPGError

#: Most progress messages per second the child sends (the last one always goes).
CHILD_PROGRESS_HZ = 30.0
#: Scheduling niceness added to the training process.
CHILD_NICE = 10
#: How long a cancelled child may take to stop before it is terminated.
CANCEL_GRACE_S = 3.0
#: How long the parent waits for a newly spawned child to say it is ready.
START_TIMEOUT_S = 120.0


class TrainingProcessError(UPGError):
    """The training process failed or died."""


def _lower_priority(pid: int = 0) -> None:
    """Raise the niceness of process ``pid`` (0: this one) to at least :data:`CHILD_NICE`.

    Below the control room: on a small machine the GUI, the engine and the preview
    get the CPU first and training takes what is left (it only gets slower, never wrong).
    """
    try:
        current = os.getpriority(os.PRIO_PROCESS, pid)
        if current < CHILD_NICE:
            os.setpriority(os.PRIO_PROCESS, pid, CHILD_NICE)
    except (AttributeError, OSError):  # no setpriority (Windows), or the process is gone already
        pass


def _warm_up() -> None:
    """Import the learners and fit a tiny clip once, so the first real job pays no start-up."""
    import numpy as np

    from app import training  # noqa: F401  (the imports are the point)
    from core.optim.base import default_settings, fit
    from core.trajectory import JointTrajectory

    t = np.arange(0.0, 2.0, 1.0 / 15.0)
    wave = 30.0 * np.sin(2 * np.pi * 1.0 * t) + 20.0 * (t > 0.5)
    traj = JointTrajectory(t, np.stack([wave, 0.5 * wave], axis=1), ("r_elbow", "r_shoulder_pitch"))
    try:
        fit(traj, "fast", default_settings("fast"), seed=0)
    except Exception:   # warming is an optimisation: a failure here shows up in the real job
        pass


def _serve(conn, cancel) -> None:
    """The child's loop: ("job", kind, payload) -> progress..., then done/cancelled/error."""
    _lower_priority()  # normally done by the parent already, right after the start
    from core.optim.threads import limit_blas_threads

    limit_blas_threads(1)  # one core for the learner, the other stays for the GUI and the engine
    from app import training  # noqa: F401  (imported before "ready": the parent's start timeout covers it)

    conn.send(("ready", os.getpid()))
    # Then the first fit (seconds: first calls into scipy and the compiled kernels), unless a job
    # is already waiting (it warms the same code itself); after it every fast job takes milliseconds.
    if not conn.poll(0.2):
        _warm_up()
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message[0] == "quit":
            return
        _, job, payload = message
        _run_one(conn, cancel, job, payload)


def _run_one(conn, cancel, job: str, payload: dict) -> None:
    from app import training

    last = [0.0]
    pending: list = [None]

    def progress(info) -> bool:
        now = time.monotonic()
        if now - last[0] >= 1.0 / CHILD_PROGRESS_HZ:
            last[0] = now
            pending[0] = None
            conn.send(("progress", info))
        else:
            pending[0] = info
        return not cancel.is_set()

    try:
        if job == "train":
            result = training.train(**payload, progress=progress)
        elif job == "compare":
            result = training.compare(**payload, progress=progress, on_row=lambda row: conn.send(("row", row)))
        elif job == "demo":
            result = training.train_demo(**payload, progress=progress)
        else:
            raise ValueError(f"unknown training job {job!r}")
        if pending[0] is not None:
            conn.send(("progress", pending[0]))
        conn.send(("done", result))
    except CancelledError as exc:
        conn.send(("cancelled", str(exc)))
    except BaseException as exc:  # noqa: BLE001 - everything reaches the parent's one error handler
        conn.send(("error", (f"{type(exc).__name__}: {exc}", traceback.format_exc())))


class TrainingProcess:
    """One warm child process that runs training jobs one at a time.

    Thread-safe: :meth:`run` holds a lock for the job's length (the app's
    training service never starts two jobs, but a second caller would wait).
    """

    def __init__(self) -> None:
        self._ctx = mp.get_context("spawn")  # never fork a process that runs Qt and engine threads
        self._lock = threading.Lock()
        self._proc = None
        self._conn = None
        self._cancel = self._ctx.Event()
        self._starting: threading.Thread | None = None
        self.pid: int | None = None
        self.starts = 0   # children spawned so far (a cancel that had to terminate one adds one)

    # --- life cycle -------------------------------------------------------------------
    def warm_up(self) -> None:
        """Start the child in the background now (the first job then finds it ready)."""
        if self._proc is None and self._starting is None:
            self._starting = threading.Thread(target=self._start_locked, name="training-process-start",
                                              daemon=True)
            self._starting.start()

    def _start_locked(self) -> None:
        with self._lock:
            try:
                self._ensure_started()
            except Exception:   # reported by the first job that needs the child
                pass
            finally:
                self._starting = None

    def _ensure_started(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            return
        self._discard()
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_serve, args=(child, self._cancel), name="training", daemon=True)
        proc.start()
        # At once, from the parent: the child's own os.nice would come only after the interpreter
        # started, and that second of imports ran at the GUI's priority.
        _lower_priority(proc.pid)
        child.close()
        self._proc, self._conn = proc, parent
        self.starts += 1
        if not parent.poll(START_TIMEOUT_S):
            self._discard()
            raise TrainingProcessError(f"the training process did not start within {START_TIMEOUT_S:g} s")
        try:
            kind, pid = parent.recv()
        except EOFError:
            code = proc.exitcode
            self._discard()
            raise TrainingProcessError(f"the training process ended while starting (exit code {code})") from None
        self.pid = pid

    def _discard(self) -> None:
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        self.pid = None
        if conn is not None:
            conn.close()
        if proc is not None:
            if proc.is_alive():
                proc.terminate()
                proc.join(1.0)
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)

    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def shutdown(self, timeout: float = 2.0) -> None:
        """Ask the child to quit (a running job is cancelled first); terminate it if it does not."""
        self._cancel.set()
        with self._lock:
            proc, conn = self._proc, self._conn
            if proc is not None and conn is not None:
                try:
                    conn.send(("quit",))
                except (OSError, ValueError):
                    pass
                proc.join(timeout)
            self._discard()

    # --- jobs ----------------------------------------------------------------------------
    def run(self, job: str, payload: dict, progress: Callable[[Any], bool],
            on_row: Callable[[Any], None] | None = None, is_cancelled: Callable[[], bool] | None = None) -> Any:
        """Run ``job`` ("train", "compare" or "demo") in the warm child; returns its result.

        ``payload`` holds the keyword arguments of :func:`app.training.train`,
        :func:`~app.training.compare` or :func:`~app.training.train_demo` (all but
        the callbacks); everything in it and the result must pickle.

        Parameters
        ----------
        progress : callable
            The worker's progress callable; ``False`` from it cancels the job.
        on_row : callable, optional
            Gets each comparison row as the child finishes it.
        is_cancelled : callable, optional
            Polled between messages, so a cancel acts even while the child is silent.

        Raises
        ------
        CancelledError, TrainingProcessError
        """
        with self._lock:
            self._ensure_started()
            self._cancel.clear()
            conn = self._conn
            try:
                conn.send(("job", job, payload))
            except (OSError, ValueError) as exc:
                self._discard()
                raise TrainingProcessError(f"the training process is gone ({exc})") from None
            return self._collect(job, conn, progress, on_row, is_cancelled)

    def _collect(self, job, conn, progress, on_row, is_cancelled) -> Any:
        cancel_at: float | None = None
        while True:
            if cancel_at is None and is_cancelled is not None and is_cancelled():
                self._cancel.set()
                cancel_at = time.monotonic()
            if cancel_at is not None and time.monotonic() - cancel_at > CANCEL_GRACE_S:
                self._discard()    # stuck in one iteration: stop it; the next job spawns a fresh child
                raise CancelledError(f"{job} cancelled (the process was stopped)")
            if not conn.poll(0.02):
                if not self._proc.is_alive() and not conn.poll(0):
                    code = self._proc.exitcode
                    self._discard()
                    raise TrainingProcessError(f"the training process ended unexpectedly (exit code {code})")
                continue
            try:
                kind, value = conn.recv()
            except EOFError:
                code = self._proc.exitcode if self._proc is not None else None
                self._discard()
                raise TrainingProcessError(f"the training process ended unexpectedly (exit code {code})") from None
            if kind == "progress":
                if progress(value) is False and cancel_at is None:
                    self._cancel.set()
                    cancel_at = time.monotonic()
            elif kind == "row":
                if on_row is not None:
                    on_row(value)
            elif kind == "done":
                return value
            elif kind == "cancelled":
                raise CancelledError(value)
            elif kind == "error":
                message, detail = value
                error = TrainingProcessError(message)
                error.detail = detail  # the child's traceback, shown in the error panel
                raise error

"""Run a training job in a child process, driven from a worker thread.

Why a process: learners are CPU-bound Python and numpy; in a thread they hold
the GIL so much that the GUI thread (which paints pyqtgraph items in Python)
got a fraction of it and redrew at 8 per second with 80 ms stalls. A child
process has its own interpreter. The worker thread that starts it stays the
unit the app sees (progress, cancel, errors); it relays progress messages from
a pipe and turns a cancel request into an Event the child's progress callback
checks (the learner then raises CancelledError). No Qt in the child.
"""

from __future__ import annotations

import multiprocessing as mp
import os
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


def _child(conn, cancel, job: str, payload: dict) -> None:
    _lower_priority()  # normally done by the parent already, right after the start
    from app import training
    from core.optim.threads import limit_blas_threads

    limit_blas_threads(1)  # one core for the learner, the other stays for the GUI and the engine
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
    finally:
        conn.close()


def run_job(job: str, payload: dict, progress: Callable[[Any], bool],
            on_row: Callable[[Any], None] | None = None, is_cancelled: Callable[[], bool] | None = None) -> Any:
    """Run ``job`` ("train", "compare" or "demo") in a spawned child; returns its result.

    ``payload`` holds the keyword arguments of :func:`app.training.train`,
    :func:`~app.training.compare` or :func:`~app.training.train_demo` (all but
    the callbacks); everything in it and the result must pickle.

    Parameters
    ----------
    progress : callable
        The worker's progress callable; ``False`` from it cancels the child.
    on_row : callable, optional
        Gets each comparison row as the child finishes it.
    is_cancelled : callable, optional
        Polled between messages, so a cancel acts even while the child is silent.

    Raises
    ------
    CancelledError, TrainingProcessError
    """
    ctx = mp.get_context("spawn")  # never fork a process that runs Qt and engine threads
    receiver, sender = ctx.Pipe(duplex=False)
    cancel = ctx.Event()
    proc = ctx.Process(target=_child, args=(sender, cancel, job, payload), name=f"train-{job}", daemon=True)
    proc.start()
    # At once, from the parent: the child's own os.nice would come only after the interpreter
    # started and unpickled the payload, and that second of imports ran at the GUI's priority
    # (measured: ~1 s of CPU at every start, right when the Training panel starts drawing).
    _lower_priority(proc.pid)
    sender.close()
    cancel_at: float | None = None
    try:
        while True:
            if cancel_at is None and is_cancelled is not None and is_cancelled():
                cancel.set()
                cancel_at = time.monotonic()
            if cancel_at is not None and time.monotonic() - cancel_at > CANCEL_GRACE_S:
                proc.terminate()
                raise CancelledError(f"{job} cancelled (the process was stopped)")
            if not receiver.poll(0.05):
                if not proc.is_alive() and not receiver.poll(0):
                    raise TrainingProcessError(f"the training process ended unexpectedly "
                                               f"(exit code {proc.exitcode})")
                continue
            try:
                kind, value = receiver.recv()
            except EOFError:
                raise TrainingProcessError(f"the training process ended unexpectedly "
                                           f"(exit code {proc.exitcode})") from None
            if kind == "progress":
                if progress(value) is False and cancel_at is None:
                    cancel.set()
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
    finally:
        receiver.close()
        proc.join(CANCEL_GRACE_S)
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)

"""An advisory lock per library file, held around every read-modify-write.

``with library_lock("show.upglib"):`` takes an exclusive ``flock`` on the
sidecar file ``show.upglib.lock``. Every writer in this project takes it (the
CLI's ``train``, ``record`` and ``library`` commands for their whole
load-edit-save, the GUI for its save), so two programs can no longer both load
version N and each save their own N+1 over the other's. It is advisory: a
program that does not take it is not stopped (atomic replace still keeps the
file whole).

Why a sidecar and not the library itself: a save replaces the library by
renaming a new file over it, so a lock on the old inode would not be seen by
the next writer. The sidecar is never deleted (deleting a lock file races
with a process that has just opened it).

Why ``fcntl.flock`` by hand rather than the ``filelock`` package: the lock
has to be re-entrant across *objects* in one process (``train`` holds it
while ``Library.save`` takes it again), which ``filelock`` gives only per
instance or with its singleton option, whose semantics changed between
releases; and the message for a held lock should say who holds it (the pid
and command line this module writes into the sidecar). That is ~80 lines on
the standard library. Linux and macOS; ``flock`` also works on NFS on Linux.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from core.errors import LibraryError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks, saves stay atomic
    fcntl = None

#: Seconds a command-line writer waits for another program's save before giving up.
DEFAULT_TIMEOUT_S = 30.0
_POLL_S = 0.02


class LibraryLockedError(LibraryError):
    """Another program held the library's lock for longer than the caller would wait."""


class _Held:
    """One lock file as held by this process: re-entrant for the thread that holds it."""

    def __init__(self) -> None:
        self.rlock = threading.RLock()
        self.count = 0
        self.fd: int | None = None


_guard = threading.Lock()
_held: dict[str, _Held] = {}


def _forget_after_fork() -> None:
    # A forked child does not hold its parent's locks in this registry's sense: it starts empty.
    global _guard
    _guard = threading.Lock()
    _held.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_after_fork)


def lock_path(path: str | Path) -> Path:
    """The sidecar lock file of library ``path`` (``LIB.lock``)."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


def holder(path: str | Path) -> str:
    """Who last took the lock of ``path`` (pid and command), as written in the sidecar; '' if unknown."""
    try:
        return lock_path(path).read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return ""


@contextmanager
def library_lock(path: str | Path, timeout_s: float = DEFAULT_TIMEOUT_S,
                 on_wait: Callable[[str], None] | None = None) -> Iterator[None]:
    """Hold the exclusive advisory lock of library ``path`` for the ``with`` block.

    Parameters
    ----------
    path : str or Path
        The library file (it need not exist yet; its folder must).
    timeout_s : float
        Longest wait (s) for another process (or another thread of this one).
    on_wait : callable, optional
        Called once with a description of the holder when the lock is busy.

    Raises
    ------
    LibraryLockedError
        Still held by someone else after ``timeout_s``.
    LibraryError
        The lock file cannot be created (read-only folder).
    """
    key = str(lock_path(Path(path).absolute()))
    with _guard:
        entry = _held.setdefault(key, _Held())
    deadline = time.monotonic() + max(0.0, timeout_s)
    if not entry.rlock.acquire(timeout=max(0.0, timeout_s)):
        raise LibraryLockedError(f"{path}: another thread of this program is saving the library; "
                                 f"waited {timeout_s:g} s")
    try:
        if entry.count == 0:
            entry.fd = _take(key, Path(path), deadline, timeout_s, on_wait)
        entry.count += 1
    except BaseException:
        entry.rlock.release()
        raise
    try:
        yield
    finally:
        entry.count -= 1
        if entry.count == 0 and entry.fd is not None:
            fd, entry.fd = entry.fd, None
            try:
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)
        entry.rlock.release()


def _take(key: str, path: Path, deadline: float, timeout_s: float, on_wait) -> int:
    try:
        fd = os.open(key, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        raise LibraryError(f"{path}: cannot create the lock file {key} ({exc.strerror or exc})") from None
    if fcntl is None:  # pragma: no cover
        return fd
    told = False
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            who = holder(path) or "unknown process"
            if time.monotonic() >= deadline:
                os.close(fd)
                raise LibraryLockedError(f"{path}: another program is saving this library ({who}); waited "
                                         f"{timeout_s:g} s for it; nothing was changed, try again") from None
            if not told and on_wait is not None:
                on_wait(f"{path} is locked by {who}; waiting up to {timeout_s:g} s")
                told = True
            time.sleep(_POLL_S)
        except OSError as exc:
            os.close(fd)
            raise LibraryError(f"{path}: cannot lock {key} ({exc.strerror or exc})") from None
    try:  # for the message another waiting program shows
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}: {' '.join(sys.argv)[:200]}\n".encode("utf-8", "replace"), 0)
    except OSError:
        pass
    return fd

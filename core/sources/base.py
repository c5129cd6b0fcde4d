"""The live skeleton-source interface and its small lock-protected frame buffer.

Every live source (file replay, the demo performer, OSC, JSON over UDP, a
camera) runs its own thread that turns input into :class:`SkeletonFrame`
objects and pushes them into a :class:`FrameBuffer`. Consumers never get one
callback per sample: they *pull*, either the newest frame (:meth:`latest`, a
GUI timer) or every frame since their last read (:meth:`drain`, the mirror and
the recorder), optionally blocking until something arrives (:meth:`wait`).

The buffer is bounded: when a consumer falls behind, the oldest frames are
dropped and counted as ``dropped_overflow``. Input that cannot be understood is
dropped and counted as ``dropped_malformed``; frames older than the newest one
already accepted (by the sender's sequence number or clock) as
``dropped_out_of_order``; a sender that restarted its counter is counted in
``restarts`` (its frames are kept). Nothing a sender does can raise in the consumer.
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass
from typing import Iterator

from core.errors import UPGError
from core.skeleton import JointSet, SkeletonFrame

#: Default number of frames a source buffers for its consumers (about 2 s at 120 Hz).
DEFAULT_CAPACITY = 256
#: Arrival times kept for the measured rate.
_RATE_WINDOW = 120


class SourceError(UPGError):
    """A source cannot be opened (bad address, port in use, missing model file) or failed while running."""


@dataclass(frozen=True, slots=True)
class ReceivedFrame:
    """One frame as a consumer gets it.

    Attributes
    ----------
    frame : SkeletonFrame
        Positions in metres; ``frame.time`` is the source's own clock (the
        file's time stamps, the sender's ``t``), or the arrival time when the
        source has none.
    received_at : float
        ``time.monotonic()`` when the source took the frame off its input:
        the clock every live consumer (watchdog, recorder, latency bench) uses.
    index : int
        Running count of frames accepted by this source (0-based).
    seq : int or None
        The sender's sequence number, where the protocol has one.
    """

    frame: SkeletonFrame
    received_at: float
    index: int
    seq: int | None = None


@dataclass(frozen=True)
class SourceStats:
    """Counters of a source (a snapshot).

    ``received`` counts frames accepted into the buffer; ``lost_frames`` those
    of them with no valid joint (tracking lost). The ``dropped_*`` counters
    are frames or packets thrown away: input that could not be parsed,
    arriving after a newer one, or pushed out of a full buffer by newer frames.
    ``restarts`` counts senders seen restarting their sequence (frames kept,
    not dropped). ``last_arrival`` is on ``time.monotonic()``; ``rate_hz`` is measured over
    the last few seconds of arrivals (0 before two frames, or after 2 s of silence).
    """

    received: int
    lost_frames: int
    dropped_malformed: int
    dropped_out_of_order: int
    dropped_overflow: int
    last_arrival: float | None
    rate_hz: float
    #: Last, with a default: code building a SourceStats without it keeps working.
    restarts: int = 0

    @property
    def dropped(self) -> int:
        return self.dropped_malformed + self.dropped_out_of_order + self.dropped_overflow

    def summary(self) -> str:
        """One human-readable line."""
        return (f"{self.received} frames ({self.lost_frames} lost-tracking) at {self.rate_hz:.1f} Hz; dropped "
                f"{self.dropped_malformed} malformed, {self.dropped_out_of_order} out of order, "
                f"{self.dropped_overflow} overflow; {self.restarts} sender restarts")


class FrameBuffer:
    """Bounded, lock-protected hand-over of frames from one source thread to consumers.

    Parameters
    ----------
    capacity : int
        Frames kept; pushing into a full buffer drops the oldest (counted).
    """

    def __init__(self, capacity: int = DEFAULT_CAPACITY):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self._frames: collections.deque[ReceivedFrame] = collections.deque()
        self._latest: ReceivedFrame | None = None
        self._cond = threading.Condition(threading.Lock())
        self.overflow = 0
        self._pushed = 0

    def push(self, item: ReceivedFrame) -> None:
        """Add a frame (source thread) and wake any waiting consumer."""
        with self._cond:
            if len(self._frames) >= self.capacity:
                self._frames.popleft()
                self.overflow += 1
            self._frames.append(item)
            self._latest = item
            self._pushed += 1
            self._cond.notify_all()

    def latest(self) -> ReceivedFrame | None:
        """The newest frame (not consumed), or None before the first."""
        with self._cond:
            return self._latest

    def drain(self) -> list[ReceivedFrame]:
        """Every frame pushed since the last drain, oldest first (consumes them)."""
        with self._cond:
            out = list(self._frames)
            self._frames.clear()
            return out

    def wait(self, timeout: float | None) -> bool:
        """Block until an undrained frame is there (True) or ``timeout`` passes (False)."""
        with self._cond:
            if self._frames:
                return True
            self._cond.wait(timeout)
            return bool(self._frames)

    def wake_all(self) -> None:
        """Release every waiting consumer (the source is closing)."""
        with self._cond:
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._frames)


class SkeletonSource:
    """Base class of live skeleton sources: a thread feeding a :class:`FrameBuffer`.

    Subclasses implement :meth:`_setup` (in the caller's thread: bind sockets,
    load files; raise :class:`SourceError` with a clear message),
    :meth:`_run` (the source thread; return when :attr:`_stop` is set) and
    optionally :meth:`_teardown` (after the thread ended). They hand frames
    to consumers with :meth:`_accept` and count bad input with
    :meth:`_count_malformed` / :meth:`_count_out_of_order` (and sender restarts
    with :meth:`_count_restart`).

    Use it as a context manager, or call :meth:`open` and :meth:`close`.

    Parameters
    ----------
    url : str
        The address it was opened from (for messages and recordings).
    capacity : int
        Buffer size in frames.
    """

    #: Joint set of the frames, where known before the first frame.
    joint_set: JointSet | None = None

    def __init__(self, url: str, capacity: int = DEFAULT_CAPACITY):
        self.url = url
        self.buffer = FrameBuffer(capacity)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._stats_lock = threading.Lock()
        self._accepted = 0
        self._lost = 0
        self._malformed = 0
        self._out_of_order = 0
        self._restarts = 0
        self._arrivals: collections.deque[float] = collections.deque(maxlen=_RATE_WINDOW)
        self._finished = threading.Event()
        self._hooks: list = []
        self.hook_errors = 0
        #: The exception that ended the source thread, if one did.
        self.error: BaseException | None = None
        #: Free-form facts about the stream (detected format, users seen ...), JSON-safe.
        self.meta: dict = {}

    # --- lifecycle -----------------------------------------------------------------
    def open(self) -> "SkeletonSource":
        """Set the source up and start its thread.

        Raises
        ------
        SourceError
            The source cannot be opened (the message says why and what to do).
        """
        if self._thread is not None:
            raise SourceError(f"{self.url}: source already opened")
        self._setup()
        self._thread = threading.Thread(target=self._thread_main, name=f"source {self.url}", daemon=True)
        self._thread.start()
        return self

    def close(self, timeout: float = 2.0) -> None:
        """Stop the thread and release the input (idempotent)."""
        self._stop.set()
        self._interrupt()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)
        self.buffer.wake_all()

    def __enter__(self) -> "SkeletonSource":
        # open_source() hands sources out already opened; entering one then just uses it.
        return self if self._thread is not None else self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def running(self) -> bool:
        """True while the source thread runs (False before open, after close, at the end of a file)."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def finished(self) -> bool:
        """True once the thread has ended (end of a play-once file, close, or an error)."""
        return self._finished.is_set()

    def _thread_main(self) -> None:
        try:
            self._run()
        except BaseException as exc:  # noqa: BLE001 - kept for the consumer; the thread just ends
            self.error = exc
        finally:
            try:
                self._teardown()
            finally:
                self._finished.set()
                self.buffer.wake_all()

    # --- subclass hooks ----------------------------------------------------------------
    def _setup(self) -> None:
        """Prepare the input in the caller's thread (may raise SourceError)."""

    def _run(self) -> None:
        raise NotImplementedError

    def _teardown(self) -> None:
        """Release the input, in the source thread after :meth:`_run` returned."""

    def _interrupt(self) -> None:
        """Make a blocking :meth:`_run` notice :attr:`_stop` (e.g. close a socket)."""

    # --- feeding (source thread) --------------------------------------------------------
    def _accept(self, frame: SkeletonFrame, received_at: float | None = None, seq: int | None = None) -> None:
        """Hand one frame to the consumers."""
        now = time.monotonic() if received_at is None else received_at
        with self._stats_lock:
            index = self._accepted
            self._accepted += 1
            if not frame.valid.any():
                self._lost += 1
            self._arrivals.append(now)
        item = ReceivedFrame(frame, now, index, seq)
        self.buffer.push(item)
        for hook in self._hooks:
            try:
                hook(item)
            except Exception:  # noqa: BLE001 - a consumer's bug must not stop the source
                with self._stats_lock:
                    self.hook_errors += 1

    def add_frame_hook(self, hook) -> None:
        """Also call ``hook(item)`` in the source thread for each accepted frame (after it is buffered).

        For latency-critical consumers (the mirror's inline mode) only: the hook
        runs in the source's thread and must be quick. Never hand it to a GUI:
        GUIs poll :meth:`latest` on a timer.
        """
        self._hooks.append(hook)

    def _count_malformed(self, n: int = 1) -> None:
        with self._stats_lock:
            self._malformed += n

    def _count_out_of_order(self, n: int = 1) -> None:
        with self._stats_lock:
            self._out_of_order += n

    def _count_restart(self) -> None:
        with self._stats_lock:
            self._restarts += 1

    # --- reading (any thread) ---------------------------------------------------------
    def latest(self) -> ReceivedFrame | None:
        """The newest frame (not consumed), or None before the first."""
        return self.buffer.latest()

    def drain(self) -> list[ReceivedFrame]:
        """Every frame since the previous drain, oldest first."""
        return self.buffer.drain()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until an undrained frame is there (True) or ``timeout`` passes (False)."""
        return self.buffer.wait(timeout)

    def frames(self, timeout: float | None = None) -> Iterator[ReceivedFrame]:
        """Yield frames as they arrive until the source ends or ``timeout`` seconds pass without one."""
        while True:
            batch = self.drain()
            if batch:
                yield from batch
                continue
            if self.finished:
                yield from self.drain()
                return
            if not self.wait(timeout) and not self.finished:
                return

    def stats(self) -> SourceStats:
        """The counters now."""
        now = time.monotonic()
        with self._stats_lock:
            arrivals = list(self._arrivals)
            received, lost = self._accepted, self._lost
            malformed, ooo, restarts = self._malformed, self._out_of_order, self._restarts
        recent = [t for t in arrivals if now - t <= 2.0]
        rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
        return SourceStats(received=received, lost_frames=lost, dropped_malformed=malformed,
                           dropped_out_of_order=ooo, dropped_overflow=self.buffer.overflow,
                           last_arrival=arrivals[-1] if arrivals else None, rate_hz=float(rate),
                           restarts=restarts)

    def raise_if_failed(self) -> None:
        """Raise the error that ended the source thread, as a :class:`SourceError`."""
        exc = self.error
        if exc is None:
            return
        if isinstance(exc, UPGError):
            raise exc
        raise SourceError(f"{self.url}: source failed: {type(exc).__name__}: {exc}") from exc

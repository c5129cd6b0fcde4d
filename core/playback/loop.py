"""An absolute-deadline real-time loop in its own thread, with timing stats.

The loop keeps a grid of deadlines ``t0 + k * period`` (``t_next += period``),
so errors never accumulate: a naive ``sleep(period)`` drifts to about 98 Hz at
100 Hz because every tick adds its own cost and wake-up delay. If a tick runs
past the next deadline the loop counts an overrun and skips ahead to the next
deadline still in the future (it never bursts to "catch up", which would send
a sink several ticks of targets back to back).

Between deadlines the loop waits on a :class:`threading.Event` rather than
sleeping, so :meth:`RealTimeLoop.wake` (an emergency stop, a command) gets the
loop thread running within a fraction of a millisecond; the wake handler runs
between ticks and does not shift the deadline grid.

With ``arrival_sync=True`` (live mirroring) the grid re-phases to arrivals:
:meth:`RealTimeLoop.arrive` (a new live pose) makes the loop tick *now* if at
least one period has passed since the previous tick, otherwise at ``previous
tick + period``. A tick that carried an arrival pushes the next fallback tick
``hold_off_periods`` periods away, so it does not land between two arrivals
and delay the next one; without arrivals the loop ticks every period. Ticks
are never closer than one period, so a per-period velocity clamp still bounds
speed in wall time; ``t`` is then the real elapsed time.

Real-time priority: with ``realtime=True`` the loop thread asks for
``SCHED_FIFO`` (:mod:`core.playback.realtime`) as it starts (before
``on_start``) and records the answer in :attr:`RealTimeLoop.realtime`.

Heartbeat: while the loop thread runs a tick or a wake handler,
:attr:`RealTimeLoop.busy` holds ``(perf_counter at the start, the thread's CPU
time at the start)``, else None (one reference assignment each way), so a
watchdog in another thread can tell a tick that is stuck computing from one
that waits for the CPU on a loaded machine (see :mod:`core.playback.watchdog`).
The tick function calls :meth:`RealTimeLoop.beat` between units of work (each
sink call), so each unit is judged on its own.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.playback.realtime import OFF, RealtimeStatus, request_realtime

#: How many recent ticks the percentiles are computed over.
STATS_WINDOW = 4096


@dataclass(frozen=True)
class TickStats:
    """Timing of the loop so far (milliseconds for the durations).

    ``lateness`` is how long after its deadline a tick started; ``jitter`` is
    ``|actual period - nominal period|`` between consecutive tick starts;
    ``cost`` is the time the tick function itself took. Percentiles are over
    the last :data:`STATS_WINDOW` ticks; NaN before there is any data.
    """

    rate_hz: float
    ticks: int
    overruns: int
    skipped: int
    wakes: int
    lateness_p50_ms: float
    lateness_p99_ms: float
    jitter_p50_ms: float
    jitter_p99_ms: float
    jitter_max_ms: float
    cost_p50_ms: float
    cost_p99_ms: float
    mean_rate_hz: float

    def summary(self) -> str:
        """One human-readable line."""
        return (f"{self.ticks} ticks at {self.mean_rate_hz:.2f} Hz (nominal {self.rate_hz:g}), "
                f"jitter p50 {self.jitter_p50_ms:.3f} ms p99 {self.jitter_p99_ms:.3f} ms "
                f"max {self.jitter_max_ms:.3f} ms, {self.overruns} overruns ({self.skipped} ticks skipped), "
                f"tick cost p50 {self.cost_p50_ms:.3f} ms p99 {self.cost_p99_ms:.3f} ms")


class RealTimeLoop:
    """Run ``tick(t, dt)`` every ``1 / rate_hz`` seconds in a dedicated thread.

    Parameters
    ----------
    rate_hz : float
        Tick rate; the deadlines are ``t0 + k / rate_hz`` on ``time.perf_counter``.
    tick : callable ``(t, dt) -> None``
        Called once per deadline; ``t`` is the scheduled time (s, loop clock,
        0 at the first tick), ``dt`` the nominal period. Exceptions are not
        caught here: the caller's tick function must handle its own errors
        (the playback engine does).
    on_wake : callable ``() -> None``, optional
        Called in the loop thread as soon as :meth:`wake` is called, between ticks.
    on_start, on_stop : callable ``() -> None``, optional
        Called in the loop thread before the first tick and after the last.
    name : str
        Thread name.
    realtime : bool
        Ask for ``SCHED_FIFO`` at ``priority`` for the loop thread (see module docstring).
    """

    def __init__(self, rate_hz: float, tick: Callable[[float, float], None],
                 on_wake: Callable[[], None] | None = None,
                 on_start: Callable[[], None] | None = None,
                 on_stop: Callable[[], None] | None = None,
                 name: str = "realtime-loop", arrival_sync: bool = False, hold_off_periods: float = 3.0,
                 realtime: bool = False, priority: int | None = None):
        if not (rate_hz > 0 and np.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self._tick = tick
        self._on_wake = on_wake
        self._on_start = on_start
        self._on_stop = on_stop
        self._name = name
        self._wake = threading.Event()
        self._arrived = threading.Event()
        self.arrival_sync = bool(arrival_sync)
        self.hold_off_periods = float(hold_off_periods)
        self.arrival_ticks = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        # Ring buffers written only by the loop thread.
        self._lateness = np.zeros(STATS_WINDOW)
        self._jitter = np.zeros(STATS_WINDOW)
        self._cost = np.zeros(STATS_WINDOW)
        self._ticks = 0
        self._overruns = 0
        self._skipped = 0
        self._wakes = 0
        self._t_first: float | None = None
        self._t_last: float | None = None
        self.start_error: BaseException | None = None
        self.want_realtime = bool(realtime)
        self.priority = priority
        self.realtime: RealtimeStatus = OFF
        #: (perf_counter, thread CPU time) at the start of the tick or wake handler running now, else None.
        self.busy: tuple[float, float] | None = None

    # --- control (any thread) -------------------------------------------------
    def start(self) -> None:
        """Start the loop thread (once)."""
        if self._thread is not None:
            raise RuntimeError("loop already started")
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """Make the loop thread call ``on_wake`` now instead of at the next deadline."""
        self._wake.set()

    def arrive(self) -> None:
        """A new live pose is there: with ``arrival_sync``, tick as soon as one period has passed."""
        if self.arrival_sync:
            self._arrived.set()
            self._wake.set()

    def stop(self, timeout: float | None = 5.0) -> None:
        """Ask the loop to end after the current tick and wait for the thread."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def beat(self) -> None:
        """Loop thread, inside a tick: "still making progress" (restarts the watchdog's stall clock)."""
        if self.busy is not None:
            self.busy = (time.perf_counter(), time.thread_time())

    @property
    def stopping(self) -> bool:
        """:meth:`stop` was called."""
        return self._stop.is_set()

    @property
    def thread(self) -> threading.Thread | None:
        return self._thread

    # --- the loop ---------------------------------------------------------------
    def _run(self) -> None:
        if self.want_realtime:      # first, so that what was granted is in the first state published
            self.realtime = request_realtime() if self.priority is None else request_realtime(self.priority)
        if self._on_start is not None:
            try:
                self._on_start()
            except BaseException as exc:  # reported to the starter, who raises it
                self.start_error = exc
                return
        np.percentile(self._jitter[:2], [50, 99])   # numpy's first percentile call costs ~20 ms: not in a tick
        period = self.period
        clock = time.perf_counter
        t0 = clock()
        t_next = t0
        k = 0          # deadline index: scheduled time of this tick is k * period
        prev_start: float | None = None
        try:
            while not self._stop.is_set():
                now = clock()
                got_arrival = False
                while now < t_next and not self._stop.is_set():
                    if self._wake.wait(t_next - now):
                        self._wake.clear()
                        self._wakes += 1
                        if self._on_wake is not None:
                            self.busy = (clock(), time.thread_time())
                            self._on_wake()
                            self.busy = None
                        if self._arrived.is_set():
                            self._arrived.clear()
                            got_arrival = True
                            # Pull the tick forward, never closer than one period to the last one.
                            t_next = min(t_next, t0 if prev_start is None else prev_start + period)
                    now = clock()
                if self._stop.is_set():
                    break
                if self._arrived.is_set():
                    self._arrived.clear()
                    got_arrival = True
                start = clock()
                self.busy = (start, time.thread_time())
                self._tick(start - t0 if self.arrival_sync else k * period, period)
                self.busy = None
                end = clock()
                i = self._ticks % STATS_WINDOW
                self._lateness[i] = max(0.0, start - t_next)
                self._jitter[i] = abs((start - prev_start) - period) if prev_start is not None else 0.0
                self._cost[i] = end - start
                self._ticks += 1
                self.arrival_ticks += got_arrival
                if self._t_first is None:
                    self._t_first = start
                self._t_last = start
                prev_start = start
                if self.arrival_sync:
                    t_next = start + (self.hold_off_periods * period if got_arrival else period)
                else:
                    t_next += period
                    k += 1
                if end > t_next and not got_arrival:
                    # Overrun: the next deadline has passed already. Skip to the
                    # first deadline still ahead instead of bursting ticks.
                    missed = int((end - t_next) // period) + 1
                    self._overruns += 1
                    self._skipped += missed
                    t_next += missed * period
                    k += missed
        finally:
            self.busy = None
            if self._on_stop is not None:
                self._on_stop()

    # --- stats (any thread; a slightly torn read only blurs a percentile) -------
    def stats(self) -> TickStats:
        """Current timing statistics."""
        n = min(self._ticks, STATS_WINDOW)
        if n == 0:
            nan = float("nan")
            return TickStats(self.rate_hz, 0, self._overruns, self._skipped, self._wakes,
                             nan, nan, nan, nan, nan, nan, nan, nan)
        late = self._lateness[:n] * 1e3
        cost = self._cost[:n] * 1e3
        # The first tick has no previous start: leave it out of the jitter.
        jit = self._jitter[:n] * 1e3 if self._ticks > STATS_WINDOW else self._jitter[1:n] * 1e3
        if jit.size == 0:
            jit = np.zeros(1)
        span = (self._t_last or 0.0) - (self._t_first or 0.0)
        ticks = self._ticks
        mean_rate = (ticks - 1) / span if ticks > 1 and span > 0 else float("nan")
        lp50, lp99 = np.percentile(late, [50, 99])
        jp50, jp99 = np.percentile(jit, [50, 99])
        cp50, cp99 = np.percentile(cost, [50, 99])
        return TickStats(
            rate_hz=self.rate_hz, ticks=ticks, overruns=self._overruns, skipped=self._skipped,
            wakes=self._wakes, lateness_p50_ms=float(lp50), lateness_p99_ms=float(lp99),
            jitter_p50_ms=float(jp50), jitter_p99_ms=float(jp99), jitter_max_ms=float(jit.max()),
            cost_p50_ms=float(cp50), cost_p99_ms=float(cp99), mean_rate_hz=float(mean_rate),
        )

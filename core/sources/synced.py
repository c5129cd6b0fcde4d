"""An arrival-synced playback engine for mirroring: a new live pose wakes the engine at once.

The stock engine ticks on a fixed grid (100 Hz), so a pose that arrives just
after a tick waits up to one period before it reaches the sinks. Here the
grid re-phases to arrivals: when :meth:`ArrivalSyncedEngine.notify_arrival`
is called (the mirror does it after each put), the engine ticks *now* if at
least one nominal period has passed since the previous tick, otherwise at
``previous tick + period``. After a tick that carried a new pose the next
fallback tick waits ``hold_off_periods`` (3) periods, so it does not land
between two arrivals and hold the next one back; without arrivals it ticks
every period (watchdog, blends and holds run as usual, the watchdog reacting
at most two periods later).

Safety is unchanged: ticks are never closer than one nominal period, and
the safety layer's velocity clamp is per nominal period, so no joint can
move faster than its limit in wall time. Ticks get the real elapsed time as
``t`` (the MuJoCo sink steps its physics by it).

This reaches into :class:`~core.playback.engine.PlaybackEngine` (it swaps
the private ``_loop`` for :class:`ArrivalSyncedLoop`); a public "tick now"
hook in the engine would make it unnecessary.
"""

from __future__ import annotations

import threading
import time

from core.playback.engine import PlaybackEngine
from core.playback.loop import STATS_WINDOW, RealTimeLoop


class ArrivalSyncedLoop(RealTimeLoop):
    """:class:`RealTimeLoop` whose next tick is pulled forward by :meth:`arrive` (never closer than a period)."""

    def __init__(self, *args, hold_off_periods: float = 3.0, **kwargs):
        super().__init__(*args, **kwargs)
        self._arrived = threading.Event()
        self.hold_off_periods = float(hold_off_periods)
        self.arrival_ticks = 0

    def arrive(self) -> None:
        """A new live pose is there: tick as soon as one period has passed since the last tick."""
        self._arrived.set()
        self._wake.set()

    def _run(self) -> None:
        if self._on_start is not None:
            try:
                self._on_start()
            except BaseException as exc:  # reported to the starter, who raises it
                self.start_error = exc
                return
        period = self.period
        clock = time.perf_counter
        t0 = clock()
        t_next = t0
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
                            self._on_wake()
                        if self._arrived.is_set():
                            self._arrived.clear()
                            got_arrival = True
                            # Pull the tick forward, but never closer than one period to the last one.
                            earliest = t0 if prev_start is None else prev_start + period
                            t_next = min(t_next, earliest)
                    now = clock()
                if self._stop.is_set():
                    break
                if self._arrived.is_set():
                    self._arrived.clear()
                    got_arrival = True
                start = clock()
                self._tick(start - t0, period)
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
                # After a tick that carried a new pose, the fallback tick waits a few periods, so it
                # does not sit between two arrivals and delay the next one; without arrivals the
                # grid is the nominal one again. An overrun skips rather than bursts.
                t_next = start + (self.hold_off_periods * period if got_arrival else period)
                if end > start + period and not got_arrival:
                    self._overruns += 1
                    missed = int((end - start - period) // period) + 1
                    self._skipped += missed
                    t_next += missed * period
        finally:
            if self._on_stop is not None:
                self._on_stop()


class ArrivalSyncedEngine(PlaybackEngine):
    """:class:`PlaybackEngine` that ticks when live poses arrive (see the module docstring).

    Same parameters as :class:`PlaybackEngine`. Pass :meth:`notify_arrival`
    as the mirror's ``on_put``.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._loop = ArrivalSyncedLoop(self.rate_hz, self._tick, on_wake=self._drain, on_start=self._open_sinks,
                                       on_stop=self._close_sinks, name="playback-engine (arrival-synced)")
        self._stats = self._loop.stats()

    def notify_arrival(self, _received_at: float | None = None) -> None:
        """Tick as soon as allowed: call after each :meth:`LiveTargets.put` (any thread)."""
        self._loop.arrive()

    @property
    def arrival_ticks(self) -> int:
        """Ticks pulled forward by an arrival so far."""
        return self._loop.arrival_ticks

"""The engine watchdog: a second, independent path to torque-off when the engine thread is stuck.

Everything that moves the robot runs in the engine's one thread, so a tick that
never ends (a motion whose schedule needs 10^298 sub-steps, a sink that
spins) would leave the servos energised and holding their last goal, with
every e-stop command queued behind the stuck tick. The watchdog is a thread of
its own (``SCHED_FIFO`` one priority above the engine where allowed) that
reads the loop's heartbeat (:attr:`RealTimeLoop.busy`) every ``poll_s`` and
acts in two ways:

1. **Bounded source work.** A call the engine marks with :class:`GuardedCalls`
   (a source's ``next``: the motion player's step) that has used more than its
   CPU budget is interrupted: :class:`SourceOverrun` is raised *inside* the
   engine thread (``PyThreadState_SetAsyncExc``), the engine records the
   fault and holds the pose. The budget is CPU time of the engine thread, not
   wall time, so a loaded machine that delays the thread never interrupts a
   healthy step.
2. **Stuck tick -> torque off.** A tick (or command) that has run for
   ``stall_s`` while using at least ``stall_cpu_s`` of CPU (it is computing,
   not waiting for the CPU), or for ``hang_s`` whatever it does (blocked), trips
   the watchdog: every sink that offers ``emergency_torque_off()`` (the servo
   sink: a broadcast written past the stuck thread) is torqued off from this
   thread, the stop is latched in the safety layer (picked up by the engine
   thread before its next sink write, so it cannot undo it) and the engine's
   state says ``estop_latched`` with the reason at once.

Why an asynchronous exception: Python cannot stop another thread's code
otherwise, and running the step in a worker thread with a timeout would only
leave a spinning worker behind. The exception is only ever raised while the
engine thread is inside a guarded call: both sides follow a two-flag protocol
(the watchdog raises ``_checking`` before it reads the active call; the engine
clears the active call, waits while ``_checking`` is up, then drops any
exception still pending), so it never lands in a sink write. A stall the
interpreter cannot interrupt (C code holding the GIL) is beyond any thread of
the process; ``python -m core estop`` from another shell still works then.
"""

from __future__ import annotations

import ctypes
import gc
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

from core.playback.realtime import ENGINE_PRIORITY, OFF, RealtimeStatus, request_realtime

_set_async_exc = ctypes.pythonapi.PyThreadState_SetAsyncExc

# Threads running a garbage collection now (ident -> the thread's CPU time when it began),
# and the CPU each thread has spent collecting so far. A full collection of a large heap
# (the app's, a long test run's) can take tens of milliseconds of CPU in whichever thread
# triggered it; that is a late tick, not a stuck one, and not the source's own work: the
# watchdog waits for it to end and a guarded call's budget does not count it.
_collecting: dict[int, float] = {}
_gc_cpu: dict[int, float] = {}


def _on_gc(phase: str, info: dict) -> None:
    ident = threading.get_ident()
    if phase == "start":
        _collecting[ident] = time.thread_time()
    else:
        began = _collecting.pop(ident, None)
        if began is not None:
            _gc_cpu[ident] = _gc_cpu.get(ident, 0.0) + time.thread_time() - began


def gc_cpu_of(ident: int) -> float:
    """CPU seconds thread ``ident`` has spent in garbage collections that have ended."""
    return _gc_cpu.get(ident, 0.0)


if _on_gc not in gc.callbacks:
    gc.callbacks.append(_on_gc)


class SourceOverrun(BaseException):
    """Raised in the engine thread when a guarded call overran its CPU budget.

    A ``BaseException``, so a source that catches ``Exception`` around its own
    loop cannot swallow it.
    """


# Default floors of the stuck-tick thresholds (s). A slow tick is not a hazard by itself (the
# servos hold the last goal; the loop counts an overrun and goes on): with two periods and one
# period of CPU, ordinary slow ticks (a garbage collection, the preview's physics, a busy machine)
# switched the torque off in the middle of a show. An emergency stop the engine does not carry
# out in time has its own, fast path (EngineEmergency.emergency_stop_sync: two ticks, >= 50 ms).
STALL_MIN_S = 0.25
STALL_CPU_MIN_S = 0.1
HANG_MIN_S = 1.0

# Floor of a source step's CPU budget (s). The budget exists to stop steps that never end
# (a schedule needing 10^298 crossings) or take seconds (10^6 knots), not to police ordinary
# ones: a thread waiting for the GIL while other Python threads of the process compute (the
# GUI, a spotter, a recorder) is woken hundreds of times a second, and each wake-up is kernel
# CPU charged to it. Measured: a 0.3 ms step took 200-330 ms of wall time and 7-15 ms of the
# engine thread's CPU with three busy threads beside it on two loaded cores, which half a
# period (5 ms) called an overrun and stopped a show mid-loop.
SOURCE_CPU_MIN_S = 0.05


@dataclass(frozen=True)
class WatchdogConfig:
    """Watchdog thresholds (seconds); ``None`` fields take the defaults from the tick period.

    ``stall_s`` (default 10 periods, at least :data:`STALL_MIN_S`) with ``stall_cpu_s``
    (default 5 periods of CPU, at least :data:`STALL_CPU_MIN_S`); ``hang_s`` (default
    20 periods, at least :data:`HANG_MIN_S`);
    ``poll_s`` (default a quarter period, at most 2.5 ms); ``source_cpu_s``:
    CPU budget of one source step (default 5 periods, at least :data:`SOURCE_CPU_MIN_S`);
    ``command_cpu_s``: of a motion switch inside the engine thread (default 100 ms).
    """

    stall_s: float | None = None
    stall_cpu_s: float | None = None
    hang_s: float | None = None
    poll_s: float | None = None
    source_cpu_s: float | None = None
    command_cpu_s: float = 0.1
    realtime: bool = True

    def resolved(self, period: float) -> "WatchdogConfig":
        return WatchdogConfig(
            stall_s=max(STALL_MIN_S, 10 * period) if self.stall_s is None else self.stall_s,
            stall_cpu_s=max(STALL_CPU_MIN_S, 5 * period) if self.stall_cpu_s is None else self.stall_cpu_s,
            hang_s=max(HANG_MIN_S, 20 * period) if self.hang_s is None else self.hang_s,
            poll_s=min(period / 4, 0.0025) if self.poll_s is None else self.poll_s,
            source_cpu_s=max(SOURCE_CPU_MIN_S, 5 * period) if self.source_cpu_s is None else self.source_cpu_s,
            command_cpu_s=self.command_cpu_s, realtime=self.realtime)


class GuardedCalls:
    """Calls of the engine thread the watchdog may interrupt (see module docstring)."""

    def __init__(self) -> None:
        # (token, cpu budget s, thread CPU time at the start, what, thread ident,
        #  the thread's garbage-collection CPU at the start) or None
        self.active: tuple | None = None
        self._checking = False
        self.interrupts = 0

    def run(self, fn: Callable[..., Any], budget_s: float, what: str, *args) -> Any:
        """``fn(*args)`` in the calling (engine) thread; raises :class:`SourceOverrun` if interrupted."""
        ident = threading.get_ident()
        try:
            self.active = (object(), float(budget_s), time.thread_time(), what, ident, gc_cpu_of(ident))
            return fn(*args)
        finally:
            self.active = None
            while self._checking:          # the watchdog is between its check and its raise
                time.sleep(0)
            _set_async_exc(ctypes.c_ulong(ident), None)    # drop one that came too late

    def interrupt_if_over(self, cpu_of: Callable[[int], float]) -> str | None:
        """Watchdog thread: interrupt the active call if over budget; returns what was interrupted."""
        a = self.active
        if a is None or a[4] in _collecting:      # a collection is not the call's work: wait for it
            return None
        if cpu_of(a[4]) - a[2] - (gc_cpu_of(a[4]) - a[5]) <= a[1]:
            return None
        self._checking = True
        try:
            if self.active is a:
                _set_async_exc(ctypes.c_ulong(a[4]), ctypes.py_object(SourceOverrun))
                self.interrupts += 1
                return a[3]
            return None
        finally:
            self._checking = False


class EngineWatchdog:
    """The watchdog thread of one engine.

    Parameters
    ----------
    loop : RealTimeLoop
        Whose heartbeat (``busy``) and thread are watched.
    config : WatchdogConfig
        Already resolved for the loop's period.
    guards : GuardedCalls
    activity : callable ``() -> str``
        What the engine thread is doing (for the trip reason).
    on_trip : callable ``(reason) -> None``
        Torque off and latch (called from the watchdog thread).
    """

    def __init__(self, loop, config: WatchdogConfig, guards: GuardedCalls,
                 activity: Callable[[], str], on_trip: Callable[[str], None], name: str = "engine-watchdog",
                 pending_stop: Callable[[], "tuple[float, str] | None"] = lambda: None):
        self.loop = loop
        self.config = config
        self.guards = guards
        self._activity = activity
        self._on_trip = on_trip
        self._pending_stop = pending_stop
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._name = name
        self._clock_ids: dict[int, int] = {}
        self.trips = 0
        self.realtime: RealtimeStatus = OFF
        self.tripped_busy: tuple | None = None     # the heartbeat that tripped (one trip per stuck tick)
        self._rebased: tuple | None = None         # (heartbeat, wall, CPU) after a garbage collection in it

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(1.0)

    def _cpu_of(self, ident: int) -> float:
        clk = self._clock_ids.get(ident)
        if clk is None:
            clk = self._clock_ids[ident] = time.pthread_getcpuclockid(ident)
        return time.clock_gettime(clk)

    def _run(self) -> None:
        cfg = self.config
        if cfg.realtime and self.loop.want_realtime:
            self.realtime = request_realtime(ENGINE_PRIORITY + 1)
        while not self._stop.wait(cfg.poll_s):
            try:
                self.check()
            except Exception:  # noqa: BLE001 - the watchdog itself must never die
                pass

    def check(self) -> None:
        """One look at the engine (the thread's loop body; also callable from a test)."""
        cfg = self.config
        thread = self.loop.thread
        if thread is None or thread.ident is None:
            return
        if not thread.is_alive():
            if not self.loop.stopping and self.tripped_busy is None:
                self._trip("engine watchdog: the engine thread died", ("dead",))
            return
        what = self.guards.interrupt_if_over(self._cpu_of)
        if what is not None:
            return                          # the engine records the overrun itself and goes on
        busy = self.loop.busy
        pending = self._pending_stop()
        if pending is not None and self.tripped_busy != ("stop", pending[0]):
            # An emergency stop asked for and not carried out within two ticks (>= 50 ms):
            # whatever the engine thread is doing, the stop is carried out from here.
            late = time.perf_counter() - pending[0]
            if late >= max(2 * self.loop.period, 0.05):
                self._trip(f"engine watchdog: the emergency stop ({pending[1]}) was not carried out by the "
                           f"engine thread within {late * 1e3:.0f} ms (it is {self._activity()}); "
                           "torque switched off from the watchdog thread", ("stop", pending[0]))
                return
        if busy is None or busy is self.tripped_busy:
            return
        if thread.ident in _collecting:           # judge only what comes after the collection
            self._rebased = (busy, time.perf_counter(), self._cpu_of(thread.ident))
            return
        # A guarded call in progress gets its own budget first (its interrupt comes then);
        # only a call that goes on computing past that as well trips the watchdog.
        active = self.guards.active
        extra = active[1] if active is not None else 0.0
        since, cpu0 = busy
        if self._rebased is not None and self._rebased[0] is busy:
            since, cpu0 = self._rebased[1], self._rebased[2]
        wall = time.perf_counter() - since
        if wall < cfg.stall_s + extra:
            return
        cpu = self._cpu_of(thread.ident) - cpu0
        if cpu >= cfg.stall_cpu_s + extra:
            why = f"computing for {wall * 1e3:.0f} ms ({cpu * 1e3:.0f} ms of CPU)"
        elif wall >= cfg.hang_s + extra:
            why = f"not answering for {wall * 1e3:.0f} ms"
        else:
            return
        self._trip(f"engine watchdog: the engine thread is stuck {why} while {self._activity()}; "
                   "torque switched off from the watchdog thread", busy)

    def _trip(self, reason: str, busy: tuple) -> None:
        self.tripped_busy = busy
        self.trips += 1
        self._on_trip(reason)

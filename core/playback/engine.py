"""The playback engine: a real-time loop stepping a target source into the sinks.

One thread (the loop's) owns everything that moves: the target source, the
blend, the :class:`~core.playback.safety.SafetyLayer` and, through it, every
sink. Other threads (GUI, CLI, a skeleton source) talk to it only through
commands, which are queued and executed by the engine thread (an emergency stop
wakes it at once), and read it only through :attr:`PlaybackEngine.state`, an
immutable snapshot replaced every tick.

Two things keep that one thread from becoming a single point of failure: the
loop thread asks for real-time scheduling (``realtime=True``, the default;
:attr:`EngineState.realtime` says what it got), and a watchdog thread
(:mod:`core.playback.watchdog`) bounds the work of a source step and torques
the servos off itself when a tick is stuck (:mod:`core.playback.emergency`).

The engine is split by idea: one tick is :mod:`core.playback.tick`, the
commands :mod:`core.playback.commands`, the published state
:mod:`core.playback.snapshots`, the stuck-thread torque off
:mod:`core.playback.emergency`, the process-wide registry of running engines
:mod:`core.playback.running`, the default player
:mod:`core.playback.player_factory`; this module holds the engine's
construction, lifecycle and its sinks' lifetime.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.errors import UPGError
from core.playback.commands import EngineCommands, PlaybackError
from core.playback.emergency import EngineEmergency
from core.playback.loop import RealTimeLoop, TickStats
from core.playback.player_factory import default_player_factory
from core.playback.running import (  # noqa: F401 - re-exported: callers name them here
    _RUNNING, SWITCH_INTERVAL_S, _acquire_switch_interval, _release_switch_interval, shut_down_running_engines)
from core.playback.safety import Fault, SafetyConfig, SafetyLayer
from core.playback.sink import Sink
from core.playback.snapshots import EngineSnapshots
from core.playback.state import EngineState, Mode
from core.playback.targets import CriticallyDampedBlend, HoldTargets, TargetSource
from core.playback.tick import REST_REACHED_DEG, EngineTick  # noqa: F401 - REST_REACHED_DEG re-exported
from core.playback.watchdog import EngineWatchdog, GuardedCalls, WatchdogConfig
from core.robot import RobotProfile

__all__ = ["PlaybackEngine", "PlaybackError", "default_player_factory"]

#: Highest tick rate: a Sync Write of 18 AX-12A goals takes about 0.6 ms at 1 Mbps and a tick
#: costs 0.2-1 ms of Python, so above 1 kHz every tick overruns (5 kHz asked: 3.9 kHz got, 2,179 overruns/s).
MAX_RATE_HZ = 1000.0


class PlaybackEngine(EngineCommands, EngineEmergency, EngineTick, EngineSnapshots):
    """Real-time playback of motions, live mirroring and holds, through one safety layer.

    Parameters
    ----------
    profile : RobotProfile
    sinks : list of Sink
        Opened in the engine thread by :meth:`start`, closed by :meth:`shutdown`.
    rate_hz : float
        Tick rate (default 100 Hz).
    watchdog_s : float
        Mirror mode: hold when live targets are older than this.
    estop_category : int
        0: torque off at once; 1: controlled stop, hold, torque off after ``torque_off_delay_s``.
    safety : SafetyConfig, optional
        Full safety settings; ``watchdog_s`` and ``estop_category`` override its fields.
    blend_s : float
        Settling time of the critically damped hand-over between sources.
    player_factory : callable ``(motion, profile, loop) -> player``, optional
        How :meth:`play` builds a player from a learned motion (called in the
        caller's thread, so a large motion never stalls the loop).
    arrival_sync : bool
        Live poses pull ticks forward (mirroring latency), see :mod:`core.playback.loop`.
    realtime : bool
        Ask for ``SCHED_FIFO`` for the loop thread (and one priority above for
        its watchdog); :attr:`EngineState.realtime` says whether it was granted.
    engine_watchdog : WatchdogConfig or None
        Thresholds of the engine watchdog (None: no watchdog thread; not advised).
    clock : callable ``() -> float``
        The clock of live-target ages (default ``time.monotonic``, the clock
        :class:`LiveTargets` stamps with); tests pass a simulated one.
    """

    def __init__(self, profile: RobotProfile, sinks: list[Sink], rate_hz: float = 100.0,
                 watchdog_s: float = 0.2, estop_category: int = 1, safety: SafetyConfig | None = None,
                 blend_s: float = 1.0, player_factory: Callable[..., Any] = default_player_factory,
                 arrival_sync: bool = False, realtime: bool = True,
                 engine_watchdog: WatchdogConfig | None = WatchdogConfig(),
                 clock: Callable[[], float] = time.monotonic):
        if not 0 < rate_hz <= MAX_RATE_HZ:     # also refuses NaN
            raise PlaybackError(f"tick rate must be above 0 and at most {MAX_RATE_HZ:g} Hz, got {rate_hz!r}")
        names = [s.name for s in sinks]
        if len(set(names)) != len(names):
            raise PlaybackError(f"sink names must be unique, got {names}")
        base = safety or SafetyConfig()
        cfg = SafetyConfig(estop_category=estop_category, stop_ramp_s=base.stop_ramp_s,
                           torque_off_delay_s=base.torque_off_delay_s, watchdog_s=watchdog_s,
                           watchdog_ease_after_s=base.watchdog_ease_after_s, safe_speed_dps=base.safe_speed_dps)
        self.profile = profile
        self.sinks = list(sinks)
        self.rate_hz = float(rate_hz)
        self.blend_s = float(blend_s)
        self._player_factory = player_factory
        self.safety = SafetyLayer(profile, self.sinks, 1.0 / self.rate_hz, cfg)
        self._loop = RealTimeLoop(self.rate_hz, self._tick, on_wake=self._drain,
                                  on_start=self._open_sinks, on_stop=self._close_sinks, name="playback-engine",
                                  arrival_sync=arrival_sync, realtime=realtime)
        self._clock = clock
        self.guards = GuardedCalls()
        self.watchdog_config = None if engine_watchdog is None else engine_watchdog.resolved(1.0 / self.rate_hz)
        self._watchdog: EngineWatchdog | None = None
        self._manual = False
        self._start_latch: str | None = None
        self.safety.beat = self._loop.beat
        self._init_emergency()
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._listeners: list[Callable[[EngineState], None]] = []
        self._listeners_lock = threading.Lock()
        self._started = threading.Event()
        self._holds_switch = False
        # engine-thread state
        n = len(profile.joints)
        self._mode = Mode.IDLE
        self._source: TargetSource = HoldTargets(np.full(n, np.nan))
        self._blend: CriticallyDampedBlend | None = None
        self._loop_motion = True
        self._hold_loop = False
        self._mirror_since = 0.0
        self._target_age: float | None = None
        self._desired = np.full(n, np.nan)
        self._t = 0.0
        self._amplitude, self._tempo, self._offset = 1.0, 1.0, 0.0
        self._source_errors = 0
        self._listener_errors = 0
        self._estop_latency_s: float | None = None
        self._opened: list[Sink] = []
        self._stats: TickStats = self._loop.stats()
        self._event_key: tuple = ()
        self._state = self._snapshot(running=False)

    # --- lifecycle (caller's thread) ---------------------------------------------
    def start(self, timeout: float = 30.0, latched: str | None = None) -> "PlaybackEngine":
        """Open the sinks (in the engine thread) and start ticking.

        ``latched``: start with the emergency stop latched for that reason, torque
        off before the first tick (an app whose stop outlives one engine: a servo sink
        turns torque on with its first write, so latching after ``start`` powered the
        servos until the stop's ramp ended).

        Raises
        ------
        UPGError
            A sink failed to open (the sinks already opened are closed again).
        """
        self._start_latch = latched
        _RUNNING.add(self)
        _acquire_switch_interval()
        self._holds_switch = True
        self._loop.start()
        if not self._started.wait(timeout):
            raise PlaybackError(f"the engine did not start within {timeout} s (a sink's open() hangs?)")
        if self._loop.start_error is not None:
            self._restore_switch_interval()
            exc = self._loop.start_error
            if isinstance(exc, UPGError):
                raise exc
            raise PlaybackError(str(exc)) from exc
        if self.watchdog_config is not None:
            self._watchdog = EngineWatchdog(self._loop, self.watchdog_config, self.guards,
                                            lambda: self.safety.activity, self._watchdog_trip,
                                            pending_stop=lambda: getattr(self, "_estop_pending", None))
            self._watchdog.start()
        return self

    def start_stepped(self) -> "PlaybackEngine":
        """Open the sinks in the calling thread and tick only on :meth:`tick_once` (no thread, no watchdog).

        For a simulated clock (tests, offline runs through the safety layer):
        the calling thread is then the engine thread, and commands resolve at
        the next :meth:`tick_once`.
        """
        self._manual = True
        self._open_sinks()
        if self._start_error is not None:
            raise self._start_error
        self._k = 0
        return self

    def tick_once(self) -> EngineState:
        """Stepped mode: carry out queued commands and run one tick at ``k / rate_hz``; returns the state."""
        if not self._manual:
            raise PlaybackError("tick_once() needs start_stepped()")
        self._drain()
        self._tick(self._k / self.rate_hz, 1.0 / self.rate_hz)
        self._k += 1
        return self._state

    def shutdown(self, timeout: float = 5.0) -> bool:
        """Stop the loop and close every sink (closing a servo sink torques it off).

        Returns
        -------
        bool
            True when the engine thread stopped and closed its sinks. False when
            it did not stop within ``timeout`` (stuck): every sink that can was
            then torqued off through its emergency path from this thread, and
            :attr:`stuck_on_shutdown` says so.
        """
        _RUNNING.discard(self)
        if self._watchdog is not None:
            self._watchdog.stop()
        if self._manual:
            self._close_sinks()
            return True
        self._loop.stop(timeout)
        self._restore_switch_interval()
        if self._loop.running:
            self.force_torque_off("shutdown: the engine thread did not stop within "
                                  f"{timeout:g} s ({self.safety.activity})")
            self.stuck_on_shutdown = True
            return False
        return True

    def _restore_switch_interval(self) -> None:
        if self._holds_switch:
            self._holds_switch = False
            _release_switch_interval()

    def __enter__(self) -> "PlaybackEngine":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.shutdown()

    @property
    def running(self) -> bool:
        return self._loop.running

    @property
    def thread(self) -> threading.Thread | None:
        return self._loop.thread

    # --- sinks' lifetime (engine thread) ----------------------------------------------
    def _open_sinks(self) -> None:
        self._start_error = None
        try:
            for s in self.sinks:
                try:
                    s.open()
                except Exception as exc:
                    raise PlaybackError(f"sink {s.name!r} failed to open: {exc}") from exc
                self._opened.append(s)
            self.safety.begin(0.0)
            self._source = HoldTargets(self.safety.commanded)
            self._mode = Mode.HOLD
            if self._start_latch:
                self.safety.emergency_stop(self._start_latch, 0.0, torque_off_now=True)
                self._enter_estop()
            self._publish()
        except BaseException as exc:
            self._close_sinks()
            self._start_error = exc if isinstance(exc, UPGError) else PlaybackError(str(exc))
            if not self._manual:
                raise
        finally:
            self._started.set()

    def _close_sinks(self) -> None:
        self._retire(None)     # a soundtrack stops with the engine
        for s in reversed(self._opened):
            try:
                s.close()
            except Exception as exc:  # noqa: BLE001 - record and close the others
                self.safety.record_fault(Fault(s.name, "close_error", f"{type(exc).__name__}: {exc}", False, self._t))
        self._opened.clear()
        self._mode = Mode.IDLE
        self._publish(running=False)

    # --- live arrivals and timing (any thread) ---------------------------------------
    def notify_arrival(self, _received_at: float | None = None) -> None:
        """A live pose was put: with ``arrival_sync``, tick as soon as allowed (any thread)."""
        self._loop.arrive()

    @property
    def arrival_ticks(self) -> int:
        """Ticks pulled forward by an arrival so far."""
        return self._loop.arrival_ticks

    def final_stats(self) -> TickStats:
        """Timing statistics now (computed on the caller's thread)."""
        return self._loop.stats()

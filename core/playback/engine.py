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
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np

from core.errors import UPGError
from core.playback.commands import EngineCommands, PlaybackError
from core.playback.emergency import EngineEmergency
from core.playback.loop import RealTimeLoop, TickStats
from core.playback.safety import Fault, SafetyConfig, SafetyLayer
from core.playback.sink import Sink
from core.playback.state import EngineState, Mode, frozen_copy
from core.playback.targets import CriticallyDampedBlend, HoldTargets, MirrorTargets, PlayerTargets, TargetSource
from core.playback.watchdog import EngineWatchdog, GuardedCalls, SourceOverrun, WatchdogConfig
from core.robot import RobotProfile

__all__ = ["PlaybackEngine", "PlaybackError", "default_player_factory"]

#: GIL switch interval while an engine runs: with the default 5 ms, any other
#: thread running pure Python (GUI, skeleton source, preview rendering) can
#: delay the loop's wake-up by up to 5 ms; 0.5 ms brings that to about 0.7 ms.
SWITCH_INTERVAL_S = 0.0005
#: How close (degrees, every joint) the stop must come to rest to count as there.
REST_REACHED_DEG = 0.5
#: Highest tick rate: a Sync Write of 18 AX-12A goals takes about 0.6 ms at 1 Mbps and a tick
#: costs 0.2-1 ms of Python, so above 1 kHz every tick overruns (5 kHz asked: 3.9 kHz got, 2,179 overruns/s).
MAX_RATE_HZ = 1000.0

# Engines running now, and the switch interval from before the first one started:
# the last engine to stop restores it (the setting is process-wide).
_switch_lock = threading.Lock()
_switch_users = 0
_switch_saved = 0.005


def _acquire_switch_interval() -> None:
    global _switch_users, _switch_saved
    with _switch_lock:
        if _switch_users == 0:
            _switch_saved = sys.getswitchinterval()
            sys.setswitchinterval(min(_switch_saved, SWITCH_INTERVAL_S))
        _switch_users += 1


def _release_switch_interval() -> None:
    global _switch_users
    with _switch_lock:
        _switch_users = max(0, _switch_users - 1)
        if _switch_users == 0:
            sys.setswitchinterval(_switch_saved)


#: Engines started in this process and not shut down: what :func:`shut_down_running_engines` stops.
_RUNNING: "weakref.WeakSet[PlaybackEngine]" = weakref.WeakSet()


def shut_down_running_engines(reason: str) -> int:
    """Emergency-stop and shut down every engine of this process still running; returns how many.

    The command line's last line of defence: an interrupt (Ctrl-C, SIGTERM, SIGHUP) that lands
    where no command handles it (between two statements of a command's setup) would otherwise end
    the process with the engine thread killed and the servos holding their goals under torque.
    """
    engines = list(_RUNNING)
    for engine in engines:
        try:
            engine.emergency_stop_sync(reason)
        finally:
            engine.shutdown()
    return len(engines)


def default_player_factory(motion: Any, profile: RobotProfile, loop: bool) -> Any:
    """Build a :class:`core.upg.player.MotionPlayer` for ``motion`` in profile joint order.

    Joints the motion does not model hold the profile's rest pose.
    """
    try:
        from core.upg.player import MotionPlayer
    except ImportError as exc:
        raise PlaybackError(f"cannot play a learned motion: core.upg.player is not available ({exc})") from None
    return MotionPlayer(motion, joint_names=profile.joint_names, loop=loop,
                        rest=dict(zip(profile.joint_names, profile.rest_deg.tolist())),
                        max_speed_dps=profile.max_speed_dps)


class PlaybackEngine(EngineCommands, EngineEmergency):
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

    # --- reading (any thread, never blocks) --------------------------------------
    @property
    def state(self) -> EngineState:
        """The latest immutable snapshot (with a watchdog trip the stuck engine thread has not seen yet)."""
        return self._overlay(self._state)

    def add_listener(self, callback: Callable[[EngineState], None]) -> None:
        """Call ``callback(state)`` from the engine thread on events (mode, e-stop, fault,
        watchdog changes), never once per tick. Keep it cheap: set a flag, post to a queue."""
        with self._listeners_lock:
            self._listeners.append(callback)

    def remove_listener(self, callback: Callable[[EngineState], None]) -> None:
        with self._listeners_lock:
            self._listeners.remove(callback)

    def wait_until(self, predicate: Callable[[EngineState], bool], timeout: float) -> bool:
        """Poll the state until ``predicate(state)`` holds; False on timeout."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate(self.state):
                return True
            time.sleep(0.002)
        return predicate(self.state)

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

    # --- one tick (engine thread) ---------------------------------------------------------
    def _tick(self, t: float, dt: float) -> None:
        self._t = t
        self.safety.activity = "engine"
        try:
            self._drain()
            self._step(t, dt)
        except SourceOverrun:     # cannot land outside a guarded call (watchdog.py); never kill the thread
            self._source_overrun("the engine", t)
        except Exception as exc:  # noqa: BLE001 - the engine thread never dies
            self.safety.record_fault(Fault("engine", "tick_error", f"{type(exc).__name__}: {exc}", True, t))
            self.safety.emergency_stop(f"engine: tick_error: {exc}", t)
            self._enter_estop()
        if self.safety.ticks % 10 == 0:
            self._stats = self._loop.stats()
        self._publish()

    def _step(self, t: float, dt: float) -> None:
        try:
            self.safety.activity = f"stepping the source ({getattr(self._source, 'kind', 'source')})"
            budget = self.watchdog_config.source_cpu_s if self.watchdog_config is not None else float("inf")
            desired = np.asarray(self.guards.run(self._source.next, budget, "source step", dt), dtype=np.float64)
        except SourceOverrun:
            desired = self._source_overrun("the source's step", t).next(dt)
        except Exception as exc:  # noqa: BLE001 - a broken source holds, it does not crash
            self._source_errors += 1
            self.safety.record_fault(Fault("source", "source_error", f"{type(exc).__name__}: {exc}", False, t))
            self._switch(HoldTargets(self.safety.commanded), Mode.HOLD, blend=False)
            desired = self._source.next(dt)
        self.safety.activity = "engine"
        age = None
        if isinstance(self._source, MirrorTargets):
            ts = self._source.last_timestamp()
            age = self._clock() - (self._mirror_since if ts is None else max(ts, self._mirror_since))
            tripped = self.safety.watchdog in ("hold", "easing")
            if tripped and age <= self.safety.config.watchdog_s:
                # Fresh targets again after a watchdog hold: hand over smoothly.
                self._blend = CriticallyDampedBlend(self.safety.commanded, self.blend_s)
        self._target_age = age
        if self._blend is not None:
            desired = self._blend.apply(desired, dt)
            if self._blend.done:
                self._blend = None
        self._desired = desired
        commanded = self.safety.tick(desired, t, age)
        if self.safety.latched:
            if self._mode != Mode.ESTOP:
                self._enter_estop()
            return
        if self._mode == Mode.PLAY and self._source.finished:
            self._switch(HoldTargets(commanded), Mode.HOLD, blend=False)
        elif self._mode == Mode.STOPPING and self._blend is None \
                and np.max(np.abs(commanded - self.safety.rest)) < REST_REACHED_DEG:
            self._mode = Mode.HOLD

    def _source_overrun(self, what: str, t: float) -> HoldTargets:
        """A guarded call was interrupted for using too much CPU: hold, with the fault recorded."""
        self._source_errors += 1
        budget = self.watchdog_config.source_cpu_s if self.watchdog_config is not None else float("nan")
        self.safety.record_fault(Fault("source", "source_overrun",
                                       f"{what} used more than {budget * 1e3:.1f} ms of CPU in one tick (a motion "
                                       "with too dense a schedule?); stopped it, holding the pose", False, t))
        self._switch(HoldTargets(self.safety.commanded), Mode.HOLD, blend=False)
        return self._source

    # --- snapshots ---------------------------------------------------------------------
    def _snapshot(self, running: bool) -> EngineState:
        sf = self.safety
        src = self._source
        player = src.player if isinstance(src, PlayerTargets) else None
        mt = getattr(player, "time", None) if player is not None else None
        return EngineState(
            mode=self._mode, t=self._t, running=running, estop_latched=sf.latched, estop_reason=sf.reason,
            estop_category=sf.config.estop_category, stop_phase=sf.stop_phase,
            faults=tuple(sf.active_faults), fault_log=tuple(sf.fault_log),
            commanded_deg=frozen_copy(sf.commanded), desired_deg=frozen_copy(self._desired),
            watchdog=sf.watchdog, target_age_s=self._target_age, blending=self._blend is not None,
            motion=src.name if isinstance(src, PlayerTargets) else None, loop=self._loop_motion,
            section=getattr(player, "section", None) if player is not None else None,
            holding=bool(getattr(player, "holding", False)) if player is not None else False,
            motion_time=float(mt) if isinstance(mt, (int, float)) and math.isfinite(mt) else None,
            amplitude=self._amplitude, tempo=self._tempo,
            offset_deg=self._offset if np.ndim(self._offset) == 0 else frozen_copy(self._offset),
            tick_stats=self._stats, sinks=tuple((s.name, sf.statuses.get(s.name)) for s in self.sinks),
            realtime=str(self._loop.realtime), engine_watchdog=self._watchdog_text(),
            counters={"limit_clips": sf.limit_clips, "velocity_clamps": sf.velocity_clamps,
                      "nan_holds": sf.nan_holds, "writes_failed": sf.writes_failed,
                      "watchdog_trips": sf.watchdog_trips, "source_errors": self._source_errors,
                      "listener_errors": self._listener_errors, "estop_latency_s": self._estop_latency_s,
                      "source_interrupts": self.guards.interrupts},
        )

    def _publish(self, running: bool = True) -> None:
        state = self._snapshot(running)
        self._state = state      # one reference assignment: readers never see a half-made state
        key = (state.mode, state.estop_latched, state.stop_phase, self.safety.faults_total, state.watchdog, running)
        if key != self._event_key:
            self._event_key = key
            with self._listeners_lock:
                listeners = list(self._listeners)
            for cb in listeners:
                try:
                    cb(state)
                except Exception:  # noqa: BLE001 - a GUI bug must not stop the robot's loop
                    self._listener_errors += 1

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

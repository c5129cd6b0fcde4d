"""What the playback engine publishes: immutable state snapshots and event listeners (a mixin).

The engine thread builds one :class:`~core.playback.state.EngineState` per
tick and replaces :attr:`PlaybackEngine.state` with it in one reference
assignment, so any thread reads it without a lock; listeners are called from
the engine thread on events only (mode, e-stop, fault, watchdog changes).
Separate from :mod:`core.playback.engine` because it is the engine's read
side: how other threads see it, never how it moves.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from core.playback.state import EngineState, frozen_copy
from core.playback.targets import PlayerTargets


class EngineSnapshots:
    """Uses the engine's ``safety``, ``sinks``, ``_loop``, ``guards``, source/mode fields and ``_overlay``."""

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

"""Torque-off paths that do not need the engine thread (a mixin of :class:`PlaybackEngine`).

The normal emergency stop is a command the engine thread carries out at once.
When that thread is stuck (see :mod:`core.playback.watchdog`) a command would
wait forever, so:

- the engine watchdog calls :meth:`EngineEmergency._watchdog_trip`,
- a caller that must stop *now* (Ctrl-C in ``play``/``mirror``, the exit path)
  calls :meth:`EngineEmergency.emergency_stop_sync`, which waits about two
  ticks for the engine thread and otherwise takes the same path itself,
- :meth:`PlaybackEngine.shutdown` takes it when the thread does not stop.

That path torques off every sink offering ``emergency_torque_off()`` (the
servo sink writes its broadcast past the stuck thread), latches the stop in
the safety layer (:meth:`~core.playback.sink_gate.SinkGate.request_stop`:
the engine thread acts on it before any further sink write) and makes
:attr:`PlaybackEngine.state` report the latch at once, although the stuck
thread has not published a snapshot since.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from concurrent.futures import TimeoutError as FutureTimeout

from core.playback.state import EngineState, Mode


class EngineEmergency:
    """Uses the engine's ``sinks``, ``safety``, ``_state``, ``_listeners`` and ``emergency_stop``."""

    def _init_emergency(self) -> None:
        self._trip_lock = threading.Lock()
        self._trip_reason: str | None = None        # watchdog/forced stop not yet seen in a snapshot
        self.emergency_log: list[str] = []          # what the emergency path did, for the operator
        self.stuck_on_shutdown = False

    # --- any thread ---------------------------------------------------------------
    def force_torque_off(self, reason: str) -> list[str]:
        """Torque off every sink that can be reached without the engine thread, and latch the stop.

        Safe from any thread, also while the engine thread is stuck. Returns
        one line per sink: what was done (``"dynamixel:/dev/pts/3: torque off
        broadcast sent"``, ``"mujoco: no emergency path (simulation)"``).
        """
        lines = []
        with self._trip_lock:
            for s in self.sinks:
                off = getattr(s, "emergency_torque_off", None)
                if off is None:
                    lines.append(f"{s.name}: no emergency path (the engine thread stops it when it runs again)")
                    continue
                try:
                    off()
                    lines.append(f"{s.name}: torque off sent")
                except Exception as exc:  # noqa: BLE001 - try every sink
                    lines.append(f"{s.name}: emergency torque off FAILED: {type(exc).__name__}: {exc}")
            self.safety.request_stop(reason, torque_already_off=True)
            if self._trip_reason is None and not self._state.estop_latched:
                self._trip_reason = reason
            self.emergency_log.extend(lines)
        self._notify_listeners(self.state)
        return lines

    def emergency_stop_sync(self, reason: str, answer_s: float | None = None) -> str:
        """Emergency stop that returns within about ``answer_s`` whatever the engine thread does.

        The normal command first; if the engine thread has not carried it out
        within ``answer_s`` (default two ticks, at least 50 ms) the emergency
        path (:meth:`force_torque_off`) is taken from this thread.

        Returns
        -------
        str
            ``"engine"`` (the engine thread stopped) or ``"emergency path"``.
        """
        answer_s = max(2.0 / self.rate_hz, 0.05) if answer_s is None else answer_s
        fut = self.emergency_stop(reason)
        if self._loop.running:
            try:
                fut.result(answer_s)
                return "engine"
            except FutureTimeout:
                pass
        self.force_torque_off(f"{reason} (the engine thread did not answer within {answer_s * 1e3:.0f} ms)")
        return "emergency path"

    # --- the watchdog's trip (watchdog thread) ------------------------------------------
    def _watchdog_trip(self, reason: str) -> None:
        self.force_torque_off(reason)

    def _watchdog_text(self) -> str:
        wd = self._watchdog
        if wd is None:
            return "off"
        text = f"on (trips {wd.trips}, source interrupts {self.guards.interrupts}"
        return text + (f"; realtime {wd.realtime})" if wd.realtime.state != "off" else ")")

    # --- reading --------------------------------------------------------------------
    def _overlay(self, state: EngineState) -> EngineState:
        """``state`` with a pending forced stop shown (the stuck thread has not published it)."""
        reason = self._trip_reason
        if reason is None:
            return state
        if state.estop_latched:
            self._trip_reason = None       # the engine thread has taken the latch over
            return state
        return dataclasses.replace(state, mode=Mode.ESTOP, estop_latched=True, estop_reason=reason,
                                   stop_phase="torque_off", t=state.t)

    def _notify_listeners(self, state: EngineState) -> None:
        with self._listeners_lock:
            listeners = list(self._listeners)
        for cb in listeners:
            try:
                cb(state)
            except Exception:  # noqa: BLE001 - a GUI bug must not stop the emergency path
                self._listener_errors += 1

    def wait_stopped(self, timeout: float) -> bool:
        """Wait until the latched stop has reached its torque-off phase (or the engine is gone)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            st = self.state
            if not self.running or (st.estop_latched and st.stop_phase == "torque_off"):
                return True
            time.sleep(0.005)
        return False

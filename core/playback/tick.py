"""One tick of the playback engine, in the engine thread (a mixin of :class:`PlaybackEngine`).

Each tick carries out the queued commands, steps the target source (under the
engine watchdog's CPU budget, :class:`~core.playback.watchdog.GuardedCalls`),
applies the hand-over blend and the mirror watchdog's target age, and passes
the result through the safety layer into the sinks; a broken or overrunning
source holds the pose, and an error in the tick itself is an emergency stop,
never the death of the thread. Separate from :mod:`core.playback.engine`
(lifecycle and construction) and :mod:`core.playback.commands` (what other
threads ask for) because it is the real-time step itself.
"""

from __future__ import annotations

import numpy as np

from core.playback.safety import Fault
from core.playback.state import Mode
from core.playback.targets import CriticallyDampedBlend, HoldTargets, MirrorTargets
from core.playback.watchdog import SourceOverrun

#: How close (degrees, every joint) the stop must come to rest to count as there.
REST_REACHED_DEG = 0.5


class EngineTick:
    """Uses the engine's ``safety``, ``guards``, ``watchdog_config``, source/mode/blend fields and ``_publish``."""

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

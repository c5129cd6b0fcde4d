"""How the safety layer talks to its sinks (a mixin of :class:`~core.playback.safety.SafetyLayer`).

Split off by idea: :mod:`core.playback.safety` decides *what* is commanded
(limits, velocity, latch, watchdog); this module is every call *to* a sink:
writing, torque off, status polling and the faults they raise, and where the
robot *is* (the measured pose that motion starts from).

Where the robot is: a real sink (servos) is believed over a simulated one (the
MuJoCo preview, ``simulated = True``). The preview's limp robot sags under
gravity after a torque-off while the real arms may rest somewhere else
(friction, a hand holding them); restarting from the preview's pose would drive
the real servos to it in one step. So while any connected real sink reports a
pose, simulated sinks are not consulted and are made to follow the real pose
(``follow_pose``) instead.

Torque is part of the latch: a sink that was on and now reports torque off
without the engine having asked for it (an external ``core estop``, a servo
that lost power and came back) latches the emergency stop, so the engine never
sends the goal that some servo firmware takes as "torque back on".

One thread calls this code, the engine's; the exception is
:meth:`SinkGate.request_stop`, which any thread may call (one reference
assignment), and which the engine thread picks up before its next sink write.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import UPGError
from core.playback.sink import Sink, SinkStatus

FAULT_LOG_SIZE = 50


@dataclass(frozen=True)
class Fault:
    """Why something stopped: a sink error, a sink alarm, a source error."""

    source: str       # sink name, "source" or "engine"
    kind: str         # "write_error", "torque_lost", "alarm", "status_error", "source_error", ...
    message: str
    fatal: bool
    t: float          # engine time (s)

    def __str__(self) -> str:
        return f"{self.source}: {self.kind}: {self.message}"


def is_simulated(sink: Sink) -> bool:
    """True for a sink that only simulates the robot (its pose never decides where motion starts)."""
    return bool(getattr(sink, "simulated", False))


class SinkGate:
    """Sink calls of the safety layer. Relies on the layer's ``sinks``, ``n``, ``lo``, ``hi``,
    ``t``, ``latched``, ``emergency_stop``, ``statuses``, fault lists and counters."""

    # --- where the robot is ------------------------------------------------------
    def measured_pose(self, fallback: np.ndarray) -> np.ndarray:
        """Per joint, the robot's measured angle (degrees, shape (n_joints,)), else ``fallback``.

        Real sinks first, in the order given: while any connected real sink
        reports a pose, only real sinks count (a joint none of them knows
        takes ``fallback``, never the preview's value). Only without a real
        measurement does the first simulated sink's pose count.
        """
        pose = np.array(fallback, dtype=np.float64)
        real = [s for s in self.sinks if not is_simulated(s)]
        sim = [s for s in self.sinks if is_simulated(s)]
        for group in (real, sim):
            measured = [m for m in (self._measured_of(s) for s in group) if m is not None]
            if not measured:
                continue
            have = np.zeros(self.n, dtype=bool)
            for m in measured:
                take = np.isfinite(m) & ~have
                pose[take] = m[take]
                have |= take
            return pose
        return pose

    def real_pose_unknown(self) -> list[str]:
        """Real sinks that measure the robot but miss some joints: ``"sink: joint, joint"`` each."""
        out = []
        for s in self.sinks:
            if is_simulated(s):
                continue
            m = self._measured_of(s)
            if m is not None and not np.isfinite(m).all():
                names = [self.profile.joint_names[i] for i in np.flatnonzero(~np.isfinite(m))]
                out.append(f"{s.name}: {', '.join(names)}")
        return out

    def has_real_pose(self) -> bool:
        return any(self._measured_of(s) is not None for s in self.sinks if not is_simulated(s))

    def _measured_of(self, sink: Sink) -> np.ndarray | None:
        st = self.statuses.get(sink.name)
        if st is None or not st.connected or st.measured_deg is None:
            return None
        m = np.asarray(st.measured_deg, dtype=np.float64).reshape(-1)
        if m.shape != (self.n,) or not np.isfinite(m).any():
            return None
        return m

    def follow_real_pose(self, pose: np.ndarray | None = None) -> None:
        """Put every simulated sink at the real robot's pose (``pose``, default the measured one)."""
        if pose is None:
            if not self.has_real_pose():
                return
            pose = self.measured_pose(np.full(self.n, np.nan))
        elif not self.has_real_pose():
            return
        for s in self.sinks:
            follow = getattr(s, "follow_pose", None)
            if follow is None or not is_simulated(s) or s.name in self.failed:
                continue
            try:
                follow(np.array(pose, dtype=np.float64))
            except Exception as exc:  # noqa: BLE001 - a preview error must not stop the robot
                self._record(self._fault(s.name, "follow_error", exc, False))

    # --- stop requests from other threads -------------------------------------------
    def request_stop(self, reason: str, torque_already_off: bool = False) -> None:
        """Latch the stop at the engine thread's next sink call (thread-safe).

        ``torque_already_off``: the caller (the engine watchdog) has torqued
        the real sinks off itself; the latch then goes straight to the
        torque-off phase whatever the category, as a category-1 hold would
        write goals to servos that are limp on purpose.
        """
        self._stop_request = (reason, bool(torque_already_off))   # one reference assignment

    def take_stop_request(self) -> bool:
        """Engine thread: act on a pending :meth:`request_stop`; True if one was pending."""
        req = self._stop_request
        if req is None:
            return False
        self._stop_request = None
        reason, torque_off = req
        if self.latched:
            if torque_off and self.stop_phase != "torque_off":
                self._torque_off_all()
                self.stop_phase = "torque_off"
                self.changed = True
            return True
        self.emergency_stop(reason, self.t, torque_off_now=torque_off)
        return True

    # --- sinks -----------------------------------------------------------------
    def _write_all(self, pose: np.ndarray, t: float) -> None:
        for s in self.sinks:
            if self.take_stop_request() and self.stop_phase == "torque_off":
                return
            if s.name in self.failed:
                continue
            self.activity = f"writing to sink {s.name!r}"
            self.beat()
            try:
                s.write(pose.copy(), t)
            except Exception as exc:  # noqa: BLE001 - any sink error takes the fault path
                self.writes_failed += 1
                kind = "torque_lost" if getattr(exc, "kind", None) == "torque_lost" else "write_error"
                self.sink_failed(s, kind, exc, t)
        self.activity = "engine"

    def sink_failed(self, sink: Sink, kind: str, exc: BaseException, t: float) -> None:
        """A sink raised: record it, stop writing to it, latch the stop."""
        msg = f"{type(exc).__name__}: {exc}" if not isinstance(exc, UPGError) else str(exc)
        self._fail(sink, kind, msg, t)

    def _fail(self, sink: Sink, kind: str, msg: str, t: float) -> None:
        self.failed.add(sink.name)
        self._record(self._fault(sink.name, kind, msg, True, t))
        # Category 0 torques it off with every other sink now; category 1 leaves its
        # actuators holding their last goal and torques it off with the others later.
        self.emergency_stop(f"{sink.name}: {kind}: {msg}", t)

    def _torque_off(self, sink: Sink) -> None:
        if sink.name in self._released:
            return
        self._released.add(sink.name)
        self.activity = f"torque off on sink {sink.name!r}"
        self.beat()
        try:
            sink.torque_off()
        except Exception as exc:  # noqa: BLE001 - record and go on with the other sinks
            self._record(self._fault(sink.name, "torque_off_error", exc, True))
        self.activity = "engine"

    def _torque_off_all(self) -> None:
        for s in self.sinks:
            self._torque_off(s)

    def _idle_all(self, t: float) -> None:
        """Torque is off: sinks that can keep reading their status (``idle``) do,
        so the operator still sees temperatures and alarms after a stop; the
        preview shows where the real robot is."""
        for s in self.sinks:
            idle = getattr(s, "idle", None)
            if idle is None:
                continue
            self.activity = f"status reads on sink {s.name!r}"
            self.beat()
            try:
                idle(t)
            except Exception as exc:  # noqa: BLE001  (nothing moves; report, never crash)
                self._record(self._fault(s.name, "status_error", exc, False, t))
        self.activity = "engine"
        self.follow_real_pose()

    def _poll_statuses(self, t: float, check_alarms: bool) -> None:
        for s in self.sinks:
            try:
                st = s.status()
            except Exception as exc:  # noqa: BLE001
                self.statuses[s.name] = None
                if check_alarms:
                    self._record(self._fault(s.name, "status_error", exc, False, t))
                continue
            self.statuses[s.name] = st
            if not check_alarms or st is None:
                continue
            for a in st.alarms:
                fault = self._fault(s.name, "alarm", f"{a.source}: {a.kind}: {a.message}", a.fatal, t)
                if self._record(fault) and a.fatal:
                    self.emergency_stop(f"{s.name}: alarm: {a.source}: {a.kind}: {a.message}", t)
            self._check_torque(s, st, t)

    def _check_torque(self, sink: Sink, st: SinkStatus, t: float) -> None:
        """Torque that went off without the engine asking latches the stop (see module docstring)."""
        if st.torque_on:
            self._torque_seen_on.add(sink.name)
            return
        if (sink.name in self._torque_seen_on and not self.latched and sink.name not in self._released
                and sink.name not in self.failed and self._stop_request is None):
            self._torque_seen_on.discard(sink.name)
            why = st.detail.get("torque_off_reason") if isinstance(st.detail, dict) else None
            self._fail(sink, "torque_lost", why or "torque went off without the engine switching it off "
                       "(an external emergency stop, or the actuators lost power)", t)

    def record_fault(self, fault) -> bool:
        """Add a fault (deduplicated while active); True when it is new."""
        return self._record(fault)

    def _record(self, fault) -> bool:
        key = (fault.source, fault.kind, fault.message)
        if key in self._fault_keys:
            return False
        self._fault_keys.add(key)
        self.faults_total += 1
        self.active_faults.append(fault)
        self.fault_log.append(fault)
        del self.fault_log[:-FAULT_LOG_SIZE]
        self.changed = True
        return True

    def _fault(self, source: str, kind: str, message, fatal: bool, t: float | None = None):
        if isinstance(message, BaseException):
            exc = message
            message = str(exc) if isinstance(exc, UPGError) else f"{type(exc).__name__}: {exc}"
        return Fault(source, kind, str(message), fatal, self.t if t is None else t)

"""The one safety layer every command to every sink passes through.

Per tick, in this order:

1. **Fault path**: read each sink's status (cheap, no I/O); a fatal alarm, or a
   sink raising from ``write``, latches the emergency stop with the reason.
   The sink that raised is written no more; the others stop per the category.
2. **Emergency-stop latch**: once latched nothing moves until :meth:`rearm`.
   Category 0 turns torque off on every sink at once; category 1 ramps the
   velocity to zero within ``stop_ramp_s``, holds, and turns torque off after
   ``torque_off_delay_s``.
3. **Watchdog** (only when the caller passes the age of its targets, i.e. in
   mirror mode): targets older than ``watchdog_s`` -> hold; older still by
   ``watchdog_ease_after_s`` -> ease to the rest pose at ``safe_speed_dps``.
4. **NaN handling**: a non-finite target holds that joint where it is.
5. **Joint limits**: clip to ``[min_deg, max_deg]``.
6. **Velocity limits**: the per-tick change is clamped to ``max_speed_dps * dt``
   with the *nominal* tick ``dt``, so the bound holds per tick whatever the loop did.

Only the engine thread calls this class (a sink is never shared between threads),
except :meth:`SafetyLayer.request_stop` (any thread). The sink calls themselves,
the torque-state check and where motion starts from (the real robot's measured
pose, never the preview's) are in :mod:`core.playback.sink_gate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import UPGError
from core.playback.sink import Sink, SinkStatus
from core.playback.sink_gate import FAULT_LOG_SIZE, Fault, SinkGate, is_simulated  # noqa: F401 (re-exported)
from core.robot import RobotProfile


class RearmRefused(UPGError):
    """Re-arming was refused because a fatal fault is still active (the message says which)."""


class EStopLatched(UPGError):
    """A motion command arrived while the emergency stop is latched: re-arm first."""


@dataclass(frozen=True)
class SafetyConfig:
    """Safety settings (seconds, degrees per second).

    ``safe_speed_dps`` is the gentle speed of watchdog easing to rest (it never
    exceeds a joint's own ``max_speed_dps``).
    """

    estop_category: int = 1
    stop_ramp_s: float = 0.1
    torque_off_delay_s: float = 1.0
    watchdog_s: float = 0.2
    watchdog_ease_after_s: float = 1.0
    safe_speed_dps: float = 30.0

    def __post_init__(self) -> None:
        if self.estop_category not in (0, 1):
            raise ValueError(f"estop_category must be 0 or 1, got {self.estop_category!r}")
        for name in ("stop_ramp_s", "torque_off_delay_s", "watchdog_s", "watchdog_ease_after_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.safe_speed_dps > 0:
            raise ValueError(f"safe_speed_dps must be positive, got {self.safe_speed_dps!r}")


def _no_beat() -> None:
    """Default progress beat (no engine watchdog)."""


class SafetyLayer(SinkGate):
    """Gate between the engine and its sinks (the only code that calls a sink).

    Parameters
    ----------
    profile : RobotProfile
        Limits, speeds and the rest pose, in joint order.
    sinks : list of Sink
    dt : float
        Nominal tick period (s) for the velocity clamp.
    config : SafetyConfig
    """

    def __init__(self, profile: RobotProfile, sinks: list[Sink], dt: float, config: SafetyConfig = SafetyConfig()):
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        self.profile = profile
        self.sinks = list(sinks)
        self.dt = float(dt)
        self.config = config
        self.n = len(profile.joints)
        self.lo = profile.min_deg
        self.hi = profile.max_deg
        self.max_step = profile.max_speed_dps * self.dt
        self.safe_step = np.minimum(self.max_step, config.safe_speed_dps * self.dt)
        self.rest = np.clip(profile.rest_deg, self.lo, self.hi)
        self.commanded = self.rest.copy()
        self._prev = self.rest.copy()
        self.t = 0.0
        # e-stop latch
        self.latched = False
        self.reason: str | None = None
        self.stop_phase = "none"      # none | ramp | hold | torque_off
        self._t_stop = 0.0
        self._v0 = np.zeros(self.n)
        # faults
        self.failed: set[str] = set()            # sinks that raised: not written until rearm
        self._released: set[str] = set()         # sinks torqued off since the latch
        self.active_faults: list[Fault] = []
        self.fault_log: list[Fault] = []
        self._fault_keys: set[tuple] = set()
        self.statuses: dict[str, SinkStatus | None] = {s.name: None for s in self.sinks}
        self._torque_seen_on: set[str] = set()   # sinks that reported torque on since begin/rearm
        self._restart_pending = False            # begin/rearm done, first goal not yet written
        self._stop_request: tuple[str, bool] | None = None   # set by any thread (request_stop)
        self.activity = "engine"                 # what the engine thread is doing (for its watchdog)
        self.beat = _no_beat                     # "still making progress", before each sink call
        # watchdog
        self.watchdog = "off"                    # off | ok | hold | easing
        self.watchdog_trips = 0
        # counters
        self.ticks = 0
        self.limit_clips = 0
        self.velocity_clamps = 0
        self.nan_holds = 0
        self.writes_failed = 0
        self.faults_total = 0                    # every fault recorded, ever
        self.changed = False                     # latch/fault state changed this tick (for listeners)

    # --- start ---------------------------------------------------------------
    def begin(self, t: float = 0.0) -> None:
        """Start from where the robot is: its measured pose (real sinks first), else rest.

        Simulated sinks (the preview) are put at that pose when it came from the real robot.
        """
        self.t = t
        self._poll_statuses(t, check_alarms=False)
        self.commanded = self._start_pose(self.rest)
        self._prev = self.commanded.copy()
        self.follow_real_pose(self.commanded)
        self._restart_pending = True

    # --- per tick ------------------------------------------------------------
    def tick(self, desired_deg: np.ndarray, t: float, target_age_s: float | None = None) -> np.ndarray:
        """Filter one tick of targets and write them to every healthy sink.

        Parameters
        ----------
        desired_deg : ndarray, shape (n_joints,)
            What the source wants (NaN = hold that joint).
        t : float
            Engine time (s).
        target_age_s : float, optional
            Seconds since the targets were last refreshed (mirror mode); None
            turns the watchdog off for this tick.

        Returns
        -------
        ndarray, shape (n_joints,)
            The pose commanded this tick (a copy).
        """
        self.t = t
        self.ticks += 1
        self.changed = False
        self.take_stop_request()            # before the statuses: its reason comes first
        self._poll_statuses(t, check_alarms=True)
        if self.latched:
            self._latched_tick(t)
            return self.commanded.copy()
        if self._restart_pending:
            # Torque comes on with this tick's first goal: start from where the robot is
            # *now* (a limp arm may have moved since begin/rearm measured it).
            self._restart_pending = False
            self.commanded = self._start_pose(self.commanded)
            self._prev = self.commanded.copy()
            self.follow_real_pose(self.commanded)
        desired = np.asarray(desired_deg, dtype=np.float64).reshape(-1)
        if desired.shape != (self.n,):
            desired = np.full(self.n, np.nan)
        step_limit = self.max_step
        self._update_watchdog(target_age_s)
        if self.watchdog == "hold":
            goal = self.commanded
        elif self.watchdog == "easing":
            goal = self.rest
            step_limit = self.safe_step
        else:
            finite = np.isfinite(desired)
            if not finite.all():
                self.nan_holds += 1
            goal = np.where(finite, desired, self.commanded)
        clipped = np.clip(goal, self.lo, self.hi)
        if np.any(clipped != goal):
            self.limit_clips += 1
        delta = clipped - self.commanded
        limited = np.clip(delta, -step_limit, step_limit)
        if np.any(limited != delta) and self.watchdog != "easing":   # easing is slow on purpose
            self.velocity_clamps += 1
        self._prev = self.commanded
        # Between commanded and the clipped goal: inside the limits, or (a robot found
        # outside them) closer to them by at most one step -- never a jump onto them.
        self.commanded = self._toward_limits(self.commanded + limited)
        self._write_all(self.commanded, t)
        return self.commanded.copy()

    def _start_pose(self, fallback: np.ndarray) -> np.ndarray:
        """Where motion (re)starts: the measured pose, *not* clipped to the limits.

        A robot found outside its joint limits (a limp arm pushed past one) is
        commanded where it is and eased back inside at the velocity limit;
        clipping here would make the first goal a jump onto the limit. Values no
        servo can report (beyond a full turn) are taken as unknown.
        """
        pose = self.measured_pose(fallback)
        pose = np.where(np.isfinite(pose) & (np.abs(pose) <= 360.0), pose, fallback)
        return np.clip(pose, np.minimum(self.lo, -360.0), np.maximum(self.hi, 360.0))

    def _toward_limits(self, pose: np.ndarray) -> np.ndarray:
        """Clip to the limits, widened to where the robot is now while it is outside them."""
        return np.clip(pose, np.minimum(self.lo, self.commanded), np.maximum(self.hi, self.commanded))

    def _connected(self, sink: Sink) -> bool:
        st = self.statuses.get(sink.name)
        return st is not None and st.connected

    def _update_watchdog(self, age: float | None) -> None:
        if age is None:
            self.watchdog = "off"
            return
        c = self.config
        if age > c.watchdog_s + c.watchdog_ease_after_s:
            state = "easing"
        elif age > c.watchdog_s:
            state = "hold"
        else:
            state = "ok"
        if state in ("hold", "easing") and self.watchdog in ("off", "ok"):
            self.watchdog_trips += 1
        self.watchdog = state

    def _latched_tick(self, t: float) -> None:
        c = self.config
        if self.stop_phase == "torque_off":
            self._idle_all(t)
            return
        if self.stop_phase in ("ramp", "hold"):
            since = t - self._t_stop
            if since >= c.torque_off_delay_s:
                self._torque_off_all()
                self.stop_phase = "torque_off"
                self.changed = True
                return
            if self.stop_phase == "ramp":
                if c.stop_ramp_s > 0 and since < c.stop_ramp_s:
                    # Velocity falls linearly to zero: a controlled stop, no jolt.
                    scale = 1.0 - since / c.stop_ramp_s
                    step = np.clip(self._v0 * scale * self.dt, -self.max_step, self.max_step)
                    self._prev = self.commanded
                    self.commanded = self._toward_limits(self.commanded + step)
                else:
                    self.stop_phase = "hold"
            self._write_all(self.commanded, t)

    # --- e-stop and rearm --------------------------------------------------------
    def emergency_stop(self, reason: str, t: float | None = None, torque_off_now: bool = False) -> None:
        """Latch the stop (the first reason is kept); category 0 (or ``torque_off_now``) torques off now."""
        t = self.t if t is None else t
        if self.latched:
            return
        self.latched = True
        self.reason = reason
        self._t_stop = t
        self.changed = True
        if self.config.estop_category == 0 or torque_off_now:
            self._torque_off_all()
            self.stop_phase = "torque_off"
        else:
            self._v0 = np.clip((self.commanded - self._prev) / self.dt,
                               -self.profile.max_speed_dps, self.profile.max_speed_dps)
            self.stop_phase = "ramp"

    def rearm(self) -> None:
        """Clear the latch when no fatal fault is active; motion resumes from the robot's measured pose.

        Sinks that can (``refresh_status``) read every actuator first, so the
        restart pose is where the real robot is now; the preview is then put
        there too (it follows the real robot, never the other way round).

        Raises
        ------
        RearmRefused
            A sink is disconnected, reports a fatal alarm, or a real sink cannot
            tell where some joint is (the message names it).
        """
        if not self.latched:
            return
        for s in self.sinks:
            refresh = getattr(s, "refresh_status", None)
            if refresh is None or s.name in self.failed and not self._connected(s):
                continue
            self.activity = f"reading every actuator of sink {s.name!r}"
            try:
                refresh(progress=self.beat)
            except Exception as exc:  # noqa: BLE001 - a sink error must not escape
                self.activity = "engine"
                raise RearmRefused(f"cannot re-arm: {s.name}: reading the robot's pose failed: {exc}") from None
        self.activity = "engine"
        self._poll_statuses(self.t, check_alarms=False)
        problems = []
        for s in self.sinks:
            st = self.statuses.get(s.name)
            if st is None:
                problems.append(f"{s.name}: status unavailable")
                continue
            if not st.connected:
                problems.append(f"{s.name}: not connected")
            problems += [f"{s.name}: {a.source}: {a.kind}: {a.message}" for a in st.alarms if a.fatal]
        if problems:
            raise RearmRefused("cannot re-arm, fatal fault still active: " + "; ".join(problems))
        unknown = self.real_pose_unknown()
        if unknown:
            raise RearmRefused("cannot re-arm: where the robot is is not known for " + "; ".join(unknown)
                               + " (no status read answered)")
        # Move on from where the robot actually is (the arms may have dropped while limp),
        # not from the last command, and never from the simulation's pose while servos report one.
        pose = self._start_pose(self.commanded)
        for s in self.sinks:
            # Optional sink methods (not in the Sink protocol): torque_on() switches
            # torque back on now (MuJoCo); re_enable_torque() with the next write (servos).
            resume = getattr(s, "torque_on", None) or getattr(s, "re_enable_torque", None)
            if resume is not None:
                try:
                    resume()
                except Exception as exc:  # noqa: BLE001 - a sink error must not escape
                    raise RearmRefused(f"cannot re-arm: {s.name}: torque on failed: {exc}") from None
        self.latched = False
        self.reason = None
        self.stop_phase = "none"
        self.failed.clear()
        self._released.clear()
        self._torque_seen_on.clear()
        self._stop_request = None
        self.active_faults.clear()
        self._fault_keys.clear()
        self.changed = True
        self.commanded = pose
        self._prev = self.commanded.copy()
        self.follow_real_pose(self.commanded)
        self._restart_pending = True
        self.watchdog = "off"

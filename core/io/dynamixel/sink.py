"""``DynamixelSink``: the playback engine's output to a real (or emulated) robot.

Per tick, :meth:`DynamixelSink.write` first reads one servo (round robin:
protocol 1.0 its whole status block, torque enable included; protocol 2.0 its
Torque Enable register), then sends every goal in one Sync Write, then
(protocol 2.0) Sync Reads more status in what is left of ``tick_budget_s``.
Reading *before* the goal write is what makes torque part of the e-stop
latch: AX-12A firmware (and the emulator's ``set_goal_enables_torque``) takes
a goal position as "torque on", so a servo switched off from outside (``core
estop`` in another shell, a servo that lost power and came back) must be seen
before the next goal undoes the stop. Torque read off while the sink had it on
raises :class:`~core.io.dynamixel.status.DynamixelError` ``kind="torque_lost"``
and sends no goal; the engine latches the stop with the reason.

A lost port or a servo that stopped answering (``silent``) raises from
``write`` too; servo alarms (overheat, overload, voltage) are reported through
:meth:`status`, fatal ones flagged. A status read that misses its slot (the
servo answered late) keeps that servo's last reading on show, counts the miss
in ``detail`` and adds a non-fatal ``missed_read`` note with the SDK's reason;
only a servo that stays silent is reported as lost.

:meth:`open` reads every servo once, so the engine starts from where the real
robot is; torque is switched on after the first goal positions are on the
bus, so a servo never jumps to a stale goal left from an earlier session.

The sink's other ideas live next to it, as mixins of :class:`DynamixelSink`:
:mod:`core.io.dynamixel.sink_status` (what was read: the published readings,
:meth:`~DynamixelSink.status`, the torque-lost and port-lost records) and
:mod:`core.io.dynamixel.sink_survey` (the patient read of every servo at open
and re-arm).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from core.io.dynamixel.bus import ServoBus
from core.io.dynamixel.sink_status import StatusPublishing
from core.io.dynamixel.sink_survey import ServoSurvey
from core.io.dynamixel.status import DynamixelError, ServoStatus
from core.playback.sink import Alarm
from core.robot import RobotProfile, load_profile

#: Tries (reply timeouts, ms) when pinging and reading every servo at open and re-arm.
OPEN_WAITS_MS = (20.0, 60.0, 150.0)


class DynamixelSink(ServoSurvey, StatusPublishing):
    """A :class:`core.playback.sink.Sink` on a Dynamixel bus.

    Parameters
    ----------
    port : str
        Serial device (``/dev/ttyUSB0``) or an emulator's pty path.
    profile : RobotProfile, optional
        Default: the built-in ``bioloid`` profile.
    protocol, baudrate : optional
        Override the profile's.
    tick_budget_s : float
        Bus time one :meth:`write` may take, status reads and goal write
        together (default 5 ms of a 10 ms tick).
    hardware_speed_limits : bool
        Also program each servo's moving speed with the profile's
        ``max_speed_dps`` on open (a second, independent velocity limit).
    require_all : bool
        :meth:`open` fails unless every profile servo answers a ping and a status read.
    latency_ms : float
        Slack on status-packet timeouts (see :class:`~core.io.dynamixel.ports.BusPortHandler`).
    silent_after, silent_after_s : int, float
        A servo counts as lost after this many unanswered reads in a row
        spanning at least this many seconds (see :class:`ServoBus`).
    write_timeout_s : float
        A port write that cannot complete in this time raises ``ServoBusError``.
    open_waits_ms : tuple of float
        Reply timeouts of the successive tries when :meth:`open` and
        :meth:`refresh_status` ping and read every servo (not time-critical).
    idle_read_s : float
        While torque is off after a stop, one status read per this many seconds
        (the operator still sees temperatures and alarms; a ``core estop`` run
        from another shell gets the bus for its read-back).
    """

    simulated = False

    def __init__(self, port: str, profile: RobotProfile | None = None, protocol: float | None = None,
                 baudrate: int | None = None, tick_budget_s: float = 0.005,
                 hardware_speed_limits: bool = True, require_all: bool = True,
                 latency_ms: float = 3.0, silent_after: int = 3, silent_after_s: float = 0.1,
                 write_timeout_s: float = 0.05, open_waits_ms: tuple[float, ...] = OPEN_WAITS_MS,
                 idle_read_s: float = 0.05):
        self.profile = profile if profile is not None else load_profile("bioloid")
        self.bus = ServoBus(port, self.profile, protocol=protocol, baudrate=baudrate, latency_ms=latency_ms,
                            silent_after=silent_after, silent_after_s=silent_after_s,
                            write_timeout_s=write_timeout_s)
        self.name = f"dynamixel:{port}"
        self.tick_budget_s = float(tick_budget_s)
        self.hardware_speed_limits = hardware_speed_limits
        self.require_all = require_all
        self.open_waits_ms = tuple(float(w) for w in open_waits_ms)
        self.idle_read_s = float(idle_read_s)
        self._lock = threading.Lock()            # guards what status() reads
        self._goal_lock = threading.Lock()       # a goal write vs. an emergency torque off
        self._shown: dict[int, ServoStatus] = {}     # servo id -> the reading on show
        self._published: dict[int, tuple] = {}       # servo id -> (angle, JSON row, alarms) of it
        self._miss_notes: dict[int, str] = {}    # servo id -> why its latest read missed
        self._missed_reads = 0
        self._connected = False
        self._torque_on = False
        self._torque_lost: str | None = None     # why torque is off although we had it on
        self._emergency_off = False              # emergency_torque_off() was called: no goals
        self._needs_torque_on = True
        self._speeds_stale = False              # set by a re-arm or reconnect: a servo may have lost power
        self._last_targets = self.profile.rest_deg.copy()
        self._port_alarm: Alarm | None = None
        self._writes = 0
        self._last_write_s = float("nan")
        self._last_idle_read = -float("inf")
        self._closed = False

    # --- Sink protocol ---------------------------------------------------------------
    def open(self) -> None:
        """Open the port, check the servos answer and read each once; torque stays off until the first write.

        Raises
        ------
        ServoBusError
            The port cannot be opened, or (``require_all``) a servo answers
            neither a ping nor a status read (the message names it).
        """
        self.bus.open()
        try:
            if self.require_all:
                missing = self._silent_servos()
                if missing:
                    raise DynamixelError(f"servo(s) {', '.join(map(str, missing))} of robot "
                                         f"{self.profile.name!r} do not answer on {self.bus.port_name}",
                                         kind="silent", servo_id=missing[0])
            wrong = self._wrong_servos()
            if wrong:
                raise DynamixelError(f"servo(s) on {self.bus.port_name} are not what robot {self.profile.name!r} "
                                     "drives, nothing was written (set them up with Dynamixel Wizard, or fix the "
                                     "profile): " + "; ".join(wrong), kind="misuse")
            if self.hardware_speed_limits:
                self.bus.write_moving_speeds(self.profile.max_speed_dps)
            unread = self._read_every_servo()
            if unread and self.require_all:
                raise DynamixelError(f"servo(s) {', '.join(map(str, unread))} of robot {self.profile.name!r} "
                                     f"answer pings but no status read on {self.bus.port_name}",
                                     kind="silent", servo_id=unread[0])
        except BaseException:
            self.bus.close()
            raise
        with self._lock:
            self._connected, self._closed, self._port_alarm = True, False, None
            self._torque_lost, self._emergency_off = None, False
        self._needs_torque_on = True
        self.bus.release()          # the engine thread takes the port on its first write

    def write(self, targets_deg: np.ndarray, t: float) -> None:
        """One tick: a status read (torque check), the Sync Write of the goals, status reads in the budget.

        Parameters
        ----------
        targets_deg : ndarray, shape (n_joints,)
            Degrees in profile joint order; NaN holds that joint's last target.
        t : float
            Engine time (s); recorded only.

        Raises
        ------
        ServoBusError
            The port is lost, a servo stopped answering, or a servo's torque
            is off although this sink switched it on (``kind="torque_lost"``;
            no goal was sent).
        """
        start = time.perf_counter()
        targets = np.asarray(targets_deg, dtype=np.float64)
        if targets.shape != self._last_targets.shape:
            raise ValueError(f"{self.name}: expected {self._last_targets.shape[0]} targets, got shape {targets.shape}")
        targets = np.where(np.isfinite(targets), targets, self._last_targets)
        read: list[ServoStatus] = []
        try:
            if not self._needs_torque_on and self._torque_on:
                st = self.bus.torque_check_step()
                if st is not None:
                    read.append(st)
                    self._check_torque(st)
            with self._goal_lock:
                if self._emergency_off:
                    raise DynamixelError(f"{self.name}: torque was switched off by the emergency path; "
                                         "no goals until re-armed", kind="torque_lost")
                self.bus.write_goal_positions(self.profile.degrees_to_positions(targets))
                if self._needs_torque_on:
                    if self._speeds_stale and self.hardware_speed_limits:
                        # A servo that lost power forgot its speed limit (0: none): set it again
                        # before its torque comes back, the second layer behind the software's.
                        self.bus.write_moving_speeds(self.profile.max_speed_dps)
                    self._speeds_stale = False
                    self.bus.set_torque(True)
                    self._needs_torque_on = False
                    with self._lock:
                        self._torque_on = True
            self._last_targets = targets
            if not read or self.bus.protocol == 2.0:
                left = self.tick_budget_s - (time.perf_counter() - start)
                read += self.bus.poll_status_step(left)
        except DynamixelError as exc:
            if exc.kind == "port_lost":
                self._mark_port_lost(str(exc))
            raise
        finally:
            self._publish(read, t)
        for st in read:
            if st.silent:
                raise DynamixelError(
                    f"servo {st.servo_id} ({st.joint}) on {self.bus.port_name} stopped answering "
                    f"({st.misses} reads in a row: {st.last_comm})", kind="silent", servo_id=st.servo_id)

    def idle(self, t: float) -> None:
        """No goals this tick (torque off after a stop): a status read every ``idle_read_s``.

        Raises
        ------
        ServoBusError
            The port is lost.
        """
        now = time.monotonic()
        if now - self._last_idle_read < self.idle_read_s:
            return
        self._last_idle_read = now
        try:
            read = self.bus.poll_status_step(self.tick_budget_s)
        except DynamixelError as exc:
            if exc.kind == "port_lost":
                self._mark_port_lost(str(exc))
            raise
        self._publish(read, None)

    def refresh_status(self, progress=None) -> None:
        """Read every servo now (before a re-arm restarts from the measured pose); engine thread.

        ``progress()``, if given, is called after each servo (the engine's heartbeat).
        """
        self._read_every_servo(progress)

    def torque_off(self) -> None:
        """Broadcast torque off (one packet); no verification, so it is fast."""
        with self._lock:
            self._torque_on = False
        try:
            self.bus.torque_off_all(verify=False)
        except DynamixelError as exc:
            if exc.kind == "port_lost":
                self._mark_port_lost(str(exc))
            raise
        self._needs_torque_on = False       # stays off until re_enable_torque()

    def emergency_torque_off(self) -> None:
        """Torque-off broadcast from ANY thread, past an engine thread that is stuck.

        No goal is written after it until :meth:`re_enable_torque` (a goal
        write already on its way finishes first: the two share a lock, waited
        for at most 20 ms, so a wedged port cannot hold this up).
        """
        got = self._goal_lock.acquire(timeout=0.02)
        try:
            self._emergency_off = True
            with self._lock:
                self._torque_on = False
            self.bus.emergency_torque_off()
        finally:
            if got:
                self._goal_lock.release()

    def re_enable_torque(self) -> None:
        """After an emergency stop is re-armed: speed limits and torque on again with the next write."""
        with self._lock:
            self._torque_lost, self._emergency_off = None, False
        self._speeds_stale = True
        self._needs_torque_on = True

    # status() (no I/O, any thread), and what it shows: core/io/dynamixel/sink_status.py

    def reconnect(self) -> list[int]:
        """Reopen the port after it was lost; torque comes back on with the next write."""
        ids = self.bus.reconnect()
        with self._lock:
            self._connected, self._port_alarm, self._torque_lost = True, None, None
        self._speeds_stale = True
        self._needs_torque_on = True
        return ids

    def close(self) -> None:
        """Torque off and close the port; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self.bus.close()
        with self._lock:
            self._connected = self._torque_on = False


#: How a sink on an emulator's pty differs from one on real servos. The emulator
#: is a Python process: on a loaded machine it (and the kernel's pty worker) can
#: be scheduled tens of milliseconds late, which real servos never are. So the
#: "silent servo" thresholds, the port write timeout and the patience at open are
#: looser there; real ports keep the hardware defaults.
EMULATOR_TOLERANCES = dict(silent_after=10, silent_after_s=1.0, write_timeout_s=1.0,
                           open_waits_ms=(50.0, 200.0, 1000.0, 3000.0))


def is_emulator_port(port: str) -> bool:
    """A pseudo-terminal is never a USB adapter: it is a servo emulator someone started."""
    return str(port).startswith("/dev/pts/")


def sink_for_port(port: str, profile: RobotProfile | None = None, **options) -> DynamixelSink:
    """The servo sink ``play``, ``mirror`` and the app use for ``port``.

    On an emulator's pty (:func:`is_emulator_port`) with :data:`EMULATOR_TOLERANCES`;
    ``options`` (any :class:`DynamixelSink` parameter) win over both.
    """
    kw = dict(EMULATOR_TOLERANCES) if is_emulator_port(port) else {}
    kw.update(options)
    return DynamixelSink(port, profile, **kw)

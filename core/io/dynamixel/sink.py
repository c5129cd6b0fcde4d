"""``DynamixelSink``: the playback engine's output to a real (or emulated) robot.

Per tick, :meth:`DynamixelSink.write` converts the targets to servo units,
sends them in one Sync Write, and spends what is left of ``tick_budget_s`` on
status reads (one servo per tick on protocol 1.0). A lost port or a servo
that stopped answering raises :class:`core.errors.ServoBusError` from
``write`` (the engine then stops safely); servo alarms (overheat, overload,
voltage) are reported through :meth:`status`, fatal ones flagged.

Torque is switched on after the first goal positions are on the bus, so a
servo never jumps to a stale goal left from an earlier session.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np

from core.io.dynamixel.bus import ServoBus
from core.io.dynamixel.status import FATAL_ALARMS, PACKET_ALARMS, DynamixelError, ServoStatus
from core.playback.sink import Alarm, SinkStatus
from core.robot import RobotProfile, load_profile


class DynamixelSink:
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
        Bus time one :meth:`write` may take, goal write and status read
        together (default 5 ms of a 10 ms tick).
    hardware_speed_limits : bool
        Also program each servo's moving speed with the profile's
        ``max_speed_dps`` on open (a second, independent velocity limit).
    require_all : bool
        :meth:`open` fails unless every profile servo answers a ping.
    latency_ms : float
        Slack on status-packet timeouts (see :class:`~core.io.dynamixel.ports.BusPortHandler`).
    silent_after, silent_after_s : int, float
        A servo counts as lost after this many unanswered reads in a row
        spanning at least this many seconds (see :class:`ServoBus`).
    write_timeout_s : float
        A port write that cannot complete in this time raises ``ServoBusError``.
    """

    def __init__(self, port: str, profile: RobotProfile | None = None, protocol: float | None = None,
                 baudrate: int | None = None, tick_budget_s: float = 0.005,
                 hardware_speed_limits: bool = True, require_all: bool = True,
                 latency_ms: float = 3.0, silent_after: int = 3, silent_after_s: float = 0.1,
                 write_timeout_s: float = 0.05):
        self.profile = profile if profile is not None else load_profile("bioloid")
        self.bus = ServoBus(port, self.profile, protocol=protocol, baudrate=baudrate, latency_ms=latency_ms,
                            silent_after=silent_after, silent_after_s=silent_after_s,
                            write_timeout_s=write_timeout_s)
        self.name = f"dynamixel:{port}"
        self.tick_budget_s = float(tick_budget_s)
        self.hardware_speed_limits = hardware_speed_limits
        self.require_all = require_all
        self._lock = threading.Lock()            # guards what status() reads
        self._published: dict[int, ServoStatus] = {}
        self._connected = False
        self._torque_on = False
        self._needs_torque_on = True
        self._last_targets = self.profile.rest_deg.copy()
        self._port_alarm: Alarm | None = None
        self._writes = 0
        self._last_write_s = float("nan")
        self._closed = False

    # --- Sink protocol ---------------------------------------------------------------
    def open(self) -> None:
        """Open the port and check the servos answer; torque stays off until the first write."""
        self.bus.open()
        try:
            if self.require_all:
                # Not time-critical: up to three tries with growing timeouts, so a
                # late answer (a busy machine, a slow USB adapter) is not taken for
                # a missing servo.
                tick_latency = self.bus.latency_ms
                try:
                    missing = []
                    for sid in self.profile.servo_ids:
                        for wait_ms in (20.0, 60.0, 150.0):
                            self.bus.set_latency_ms(max(tick_latency, wait_ms))
                            if self.bus.ping(sid) is not None:
                                break
                        else:
                            missing.append(sid)
                finally:
                    self.bus.set_latency_ms(tick_latency)
                if missing:
                    raise DynamixelError(f"servo(s) {', '.join(map(str, missing))} of robot "
                                         f"{self.profile.name!r} do not answer on {self.bus.port_name}",
                                         kind="silent", servo_id=missing[0])
            if self.hardware_speed_limits:
                self.bus.write_moving_speeds(self.profile.max_speed_dps)
        except BaseException:
            self.bus.close()
            raise
        with self._lock:
            self._connected, self._closed, self._port_alarm = True, False, None
        self._needs_torque_on = True
        self.bus.release()          # the engine thread takes the port on its first write

    def write(self, targets_deg: np.ndarray, t: float) -> None:
        """One tick: Sync Write of the goals, then status reads within the budget.

        Parameters
        ----------
        targets_deg : ndarray, shape (n_joints,)
            Degrees in profile joint order; NaN holds that joint's last target.
        t : float
            Engine time (s); recorded only.

        Raises
        ------
        ServoBusError
            The port is lost, or a servo stopped answering.
        """
        start = time.perf_counter()
        targets = np.asarray(targets_deg, dtype=np.float64)
        if targets.shape != self._last_targets.shape:
            raise ValueError(f"{self.name}: expected {self._last_targets.shape[0]} targets, got shape {targets.shape}")
        targets = np.where(np.isfinite(targets), targets, self._last_targets)
        try:
            self.bus.write_goal_positions(self.profile.degrees_to_positions(targets))
            if self._needs_torque_on:
                self.bus.set_torque(True)
                self._needs_torque_on = False
                with self._lock:
                    self._torque_on = True
            self._last_targets = targets
            left = self.tick_budget_s - (time.perf_counter() - start)
            read = self.bus.poll_status_step(left)
        except DynamixelError as exc:
            if exc.kind == "port_lost":
                self._mark_port_lost(str(exc))
            raise
        with self._lock:
            for st in read:
                self._published[st.servo_id] = dataclasses.replace(st)
            self._writes += 1
            self._last_write_s = t
        for st in read:
            if st.silent:
                raise DynamixelError(
                    f"servo {st.servo_id} ({st.joint}) on {self.bus.port_name} stopped answering "
                    f"({st.misses} reads in a row: {st.last_comm})", kind="silent", servo_id=st.servo_id)

    def idle(self, t: float) -> None:
        """No goals this tick (torque off after a stop): spend the tick's budget on status reads.

        Raises
        ------
        ServoBusError
            The port is lost.
        """
        try:
            read = self.bus.poll_status_step(self.tick_budget_s)
        except DynamixelError as exc:
            if exc.kind == "port_lost":
                self._mark_port_lost(str(exc))
            raise
        with self._lock:
            for st in read:
                self._published[st.servo_id] = dataclasses.replace(st)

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

    def re_enable_torque(self) -> None:
        """After an emergency stop is re-armed: torque on again with the next write."""
        self._needs_torque_on = True

    def status(self) -> SinkStatus:
        """The latest readings (no I/O; safe from any thread)."""
        with self._lock:
            published = dict(self._published)
            alarms: list[Alarm] = [] if self._port_alarm is None else [self._port_alarm]
            connected, torque_on = self._connected, self._torque_on
            writes, last_t = self._writes, self._last_write_s
        measured = np.full(len(self.profile.joints), np.nan)
        servos = {}
        for k, sid in enumerate(self.profile.servo_ids):
            st = published.get(sid)
            if st is None:
                continue
            measured[k] = st.position_deg
            servos[str(sid)] = st.to_json()
            for kind in st.alarms:
                if kind in PACKET_ALARMS:
                    continue
                alarms.append(Alarm(source=f"servo {sid}", kind=kind, fatal=kind in FATAL_ALARMS,
                                    message=_alarm_text(st, kind)))
        detail = {"port": self.bus.port_name, "protocol": self.bus.protocol,
                  "model": self.bus.table.model, "writes": writes, "last_write_t": last_t,
                  "servos": servos}
        return SinkStatus(connected=connected, torque_on=torque_on, measured_deg=measured,
                          alarms=alarms, detail=detail)

    def reconnect(self) -> list[int]:
        """Reopen the port after it was lost; torque comes back on with the next write."""
        ids = self.bus.reconnect()
        with self._lock:
            self._connected, self._port_alarm = True, None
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

    # --- helpers -----------------------------------------------------------------------
    def _mark_port_lost(self, message: str) -> None:
        with self._lock:
            self._connected = False
            self._port_alarm = Alarm(source=f"port {self.bus.port_name}", kind="port_lost",
                                     message=message, fatal=True)


def _alarm_text(st: ServoStatus, kind: str) -> str:
    who = f"servo {st.servo_id} ({st.joint})"
    if kind == "silent":
        return f"{who} does not answer: {st.last_comm}"
    if kind == "overheat":
        return f"{who} overheating ({st.temperature_c:.0f} C)"
    if kind == "overload":
        return f"{who} overloaded (load {st.load:+.2f})"
    if kind == "voltage":
        return f"{who} supply voltage out of range ({st.voltage_v:.1f} V)"
    return f"{who} reports {kind.replace('_', ' ')}"


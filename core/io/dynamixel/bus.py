"""The Dynamixel bus over the official ``dynamixel_sdk``.

One :class:`ServoBus` drives the servos of one robot profile on one serial
port. Per tick the caller sends every goal position in ONE Sync Write
(:meth:`ServoBus.write_goal_positions`), then spends the time left in the tick
on status reads (:meth:`ServoBus.poll_status_step`): protocol 1.0 has no Sync
Read, so one servo is read per step, round robin; protocol 2.0 reads as many
servos as fit the budget with one Sync Read.

The class is split by idea: port ownership, SDK error translation and
single transactions are :mod:`.bus_transport`, torque off (also the
any-thread emergency path) is :mod:`.bus_torque_off`, status reading is
:mod:`.bus_status`; this module holds the bus itself (open/close,
discovery, writes).

Threading: exactly one thread owns the port (the SDK's ``is_using`` flag is
not a lock). The owner is the first thread that does I/O after :meth:`open`
or :meth:`release`; any other thread then gets ``RuntimeError`` while the
owner is alive, and two overlapping calls raise too. Hand the bus to another
thread with :meth:`release`. The one exception is
:meth:`ServoBus.emergency_torque_off`, safe from any thread (the engine
watchdog's path past a stuck owner).

Every failure of the SDK (its COMM_* result, the servo's error byte, or a
pyserial exception when the adapter disappears) becomes one
:class:`~core.io.dynamixel.status.DynamixelError` (a
:class:`core.errors.ServoBusError`) carrying the SDK's own text.
"""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Iterable

import dynamixel_sdk
import numpy as np

from core.io.dynamixel.control_tables import ControlTable, control_table, table_for_protocol
from core.io.dynamixel.bus_status import StatusReading
from core.io.dynamixel.bus_torque_off import BROADCAST_ID, TorqueOff  # noqa: F401 - BROADCAST_ID re-exported
from core.io.dynamixel.bus_transport import (  # noqa: F401 - re-exported: older imports name them here
    _CORRUPT, _NO_DATA_TEXT, _PORT_ERRORS, COMM_SUCCESS, MAX_TAKEN_REPLIES, BusTransport)
from core.io.dynamixel.ports import SDK_BAUDRATES, BusPortHandler
from core.errors import ProfileError
from core.io.dynamixel.status import DynamixelError, ServoStatus
from core.robot import RobotProfile


class ServoBus(BusTransport, TorqueOff, StatusReading):
    """The servos of ``profile`` on serial port ``port``.

    Parameters
    ----------
    port : str
        Device path (``/dev/ttyUSB0``, or the emulator's pty).
    profile : RobotProfile
        Servo IDs (in joint order), servo model and default protocol/baud rate.
    protocol : float, optional
        1.0 or 2.0; default the profile's.
    baudrate : int, optional
        Default the profile's; must be one the SDK accepts.
    latency_ms : float
        Slack on every status-packet timeout (see :class:`BusPortHandler`).
    silent_after : int
        Consecutive unanswered reads after which a servo is flagged ``silent``...
    silent_after_s : float
        ... provided its first miss is at least this old: a servo answering
        late once or twice on a loaded machine is not a lost servo, and one
        that is really gone is flagged within this time (a missed read is
        retried at the next tick).
    write_timeout_s : float
        A write the port cannot take in this time raises (port wedged).
    """

    def __init__(self, port: str, profile: RobotProfile, protocol: float | None = None,
                 baudrate: int | None = None, latency_ms: float = 3.0, silent_after: int = 3,
                 silent_after_s: float = 0.1, write_timeout_s: float = 0.05, any_model: bool = False):
        self.port_name = str(port)
        self.profile = profile
        self.protocol = float(protocol if protocol is not None else profile.protocol)
        if self.protocol not in (1.0, 2.0):
            raise DynamixelError(f"protocol must be 1 or 2, got {protocol!r}", kind="misuse")
        self.baudrate = int(baudrate if baudrate is not None else profile.baudrate)
        self.table: ControlTable = self._pick_table(profile, self.protocol, any_model)
        self.ids: tuple[int, ...] = profile.servo_ids
        self.latency_ms = float(latency_ms)
        self.silent_after = int(silent_after)
        self.silent_after_s = float(silent_after_s)
        self.write_timeout_s = float(write_timeout_s)
        self.statuses: dict[int, ServoStatus] = {
            j.servo_id: ServoStatus(j.servo_id, j.name) for j in profile.joints}
        self.port_lost = False
        self.taken_replies = 0      # replies another reader of the port took, in a row (see _sdk)
        self.torque_commanded = False
        self.reads = 0              # status reads attempted (servo-reads, Sync Read counts each servo)
        self.read_misses = 0        # ... of which got no valid answer in time
        self._ph = dynamixel_sdk.PacketHandler(self.protocol)
        self._port: BusPortHandler | None = None
        self._goal_writer: dynamixel_sdk.GroupSyncWrite | None = None
        self._poll_next = 0
        self._torque_next = 0
        self._retry_id: int | None = None
        self._owner: threading.Thread | None = None
        self._io_lock = threading.Lock()

    @staticmethod
    def _pick_table(profile: RobotProfile, protocol: float, any_model: bool = False) -> ControlTable:
        """The profile's servo model's control table; with ``any_model``, else the protocol's default.

        Driving a model with another model's register map sends the wrong goals (an MX-28 driven
        as an AX-12A got goals out of its range after torque came on), so that is refused unless
        ``any_model``: ``estop``'s read-back, which only reads and clears Torque Enable (the same
        register on every model of a protocol).
        """
        name = profile.servo_model.name
        where = profile.path or profile.name
        try:
            table = control_table(name)
        except ProfileError as exc:
            if any_model:
                return table_for_protocol(protocol)
            raise DynamixelError(f"{where}: {exc}: the servo bus drives only those models (another model's "
                                 "register map would send the wrong goals)", kind="misuse") from None
        if table.protocol != protocol:
            if any_model:
                return table_for_protocol(protocol)
            raise DynamixelError(f"{where}: servo model {table.model} speaks protocol {table.protocol:g}, "
                                 f"not {protocol:g}", kind="misuse")
        return table

    # --- open / close -----------------------------------------------------------
    def open(self) -> None:
        """Open the port at the baud rate; the calling thread becomes the owner.

        Raises
        ------
        DynamixelError
            kind ``port_open``: the port does not exist, is not a tty, or the
            baud rate is not one the SDK supports.
        """
        if self.baudrate not in SDK_BAUDRATES:
            raise DynamixelError(f"baud rate {self.baudrate} is not supported by dynamixel_sdk "
                                 f"(one of {', '.join(map(str, SDK_BAUDRATES))})", kind="port_open")
        port = BusPortHandler(self.port_name, latency_ms=self.latency_ms, write_timeout_s=self.write_timeout_s)
        try:
            ok = port.setBaudRate(self.baudrate)     # opens the port
        except _PORT_ERRORS as exc:
            raise DynamixelError(f"cannot open servo port {self.port_name}: {exc}", kind="port_open") from None
        if not ok:
            raise DynamixelError(f"cannot set baud rate {self.baudrate} on {self.port_name}", kind="port_open")
        self._port = port
        self.port_lost = False
        goal = self.table.reg("goal_position")
        self._goal_writer = dynamixel_sdk.GroupSyncWrite(port, self._ph, goal.address, goal.size)
        for sid in self.ids:
            self._goal_writer.addParam(sid, [0] * goal.size)
        self._owner = threading.current_thread()

    def close(self) -> None:
        """Torque off (broadcast, best effort) and close the port; safe to call twice."""
        if self._port is None:
            return
        with contextlib.suppress(DynamixelError, RuntimeError):
            if self._port.is_open and not self.port_lost:
                self.torque_off_all(verify=False)
        with contextlib.suppress(*_PORT_ERRORS):
            self._port.closePort()
        self._port = None
        self._goal_writer = None

    def reconnect(self) -> list[int]:
        """Close and reopen the port, then ping the profile's servos.

        Torque is left as the servos report it (a servo that lost power comes
        back with torque off); the caller re-enables it deliberately.

        Returns
        -------
        list of int
            IDs that answered.
        """
        if self._port is not None:
            with contextlib.suppress(*_PORT_ERRORS):
                self._port.closePort()
            self._port = None
        self.open()
        for st in self.statuses.values():
            st.misses = 0
            st.alarms = tuple(a for a in st.alarms if a not in ("port_lost", "silent"))
        return [sid for sid in self.ids if self.ping(sid) is not None]

    def __enter__(self) -> "ServoBus":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- discovery -------------------------------------------------------------
    def ping(self, servo_id: int) -> int | None:
        """Model number of ``servo_id``, or None if it does not answer."""
        with self._owned():
            model, result, _err = self._sdk("ping", self._ph.ping, self._port, int(servo_id),
                                           garbage=(0, _CORRUPT, 0))
        return int(model) if result == COMM_SUCCESS else None

    def wait_until_answering(self, timeout_s: float, ids: Iterable[int] | None = None) -> list[int]:
        """Ping ``ids`` (default the profile's) until each has answered once, or ``timeout_s`` passed.

        For a bus that is known to come up (our own emulator starting): waits
        for it instead of racing it. Returns the IDs that never answered.
        """
        waiting = list(self.ids if ids is None else ids)
        deadline = time.monotonic() + timeout_s
        saved = self.latency_ms
        try:
            self.set_latency_ms(max(saved, 50.0))
            while waiting and time.monotonic() < deadline:
                waiting = [sid for sid in waiting if self.ping(sid) is None]
        finally:
            self.set_latency_ms(saved)
        return waiting

    def scan(self, ids: Iterable[int] | None = None) -> dict[int, int]:
        """Ping ``ids`` (default the profile's); returns ID -> model number of those answering."""
        found: dict[int, int] = {}
        for sid in (self.ids if ids is None else ids):
            model = self.ping(sid)
            if model is not None:
                found[int(sid)] = model
        return found

    # --- writes ------------------------------------------------------------------
    def _sync_write(self, what: str, reg_name: str, values: np.ndarray) -> None:
        reg = self.table.reg(reg_name)
        values = np.asarray(values)
        if values.shape != (len(self.ids),):
            raise ValueError(f"{what}: expected shape ({len(self.ids)},), got {values.shape}")
        top = reg.maximum if reg.maximum is not None else (1 << (8 * reg.size)) - 1
        if reg_name == "goal_position":
            writer = self._goal_writer
        else:
            writer = dynamixel_sdk.GroupSyncWrite(self._port, self._ph, reg.address, reg.size)
        for sid, v in zip(self.ids, values.tolist()):
            v = int(v)
            if not (reg.minimum <= v <= top):
                raise ValueError(f"{what}: value {v} for servo {sid} is outside {reg.minimum}..{top}")
            data = list(v.to_bytes(reg.size, "little"))
            if not writer.changeParam(sid, data):
                writer.addParam(sid, data)
        with self._owned():
            result = self._sdk(what, writer.txPacket)
        if result != COMM_SUCCESS:
            raise self._comm_error(what, result, None)

    def write_goal_positions(self, positions: np.ndarray) -> None:
        """Send every goal position in ONE Sync Write (no reply: it is a broadcast).

        Parameters
        ----------
        positions : ndarray of int, shape (n_joints,)
            Raw servo units in profile joint order (0..1023 on AX-12A).
        """
        self._sync_write("goal position sync write", "goal_position", positions)

    def write_moving_speeds(self, speeds_dps: np.ndarray) -> None:
        """Hardware velocity limits: moving speed (AX-12A) / profile velocity (XM430).

        Parameters
        ----------
        speeds_dps : ndarray, shape (n_joints,)
            Degrees per second, > 0 (0 would mean "no limit" to the servo).
        """
        raw = np.array([self.table.dps_to_speed(s) for s in np.asarray(speeds_dps, dtype=float)])
        self._sync_write("moving speed sync write", "moving_speed", raw)

    def set_torque(self, on: bool) -> None:
        """Torque enable for every profile servo in one Sync Write (off: see :meth:`torque_off_all`)."""
        if not on:
            self.torque_off_all(verify=False)
            return
        self._sync_write("torque enable sync write", "torque_enable", np.ones(len(self.ids), dtype=int))
        self.torque_commanded = True

    def write_register(self, servo_id: int, name: str, value: int) -> None:
        """Write one register of one servo and check its status packet."""
        reg = self.table.reg(name)
        with self._owned():
            _data, result, error = self._sdk(f"write {name}", self._transact, int(servo_id),
                                             dynamixel_sdk.INST_WRITE, reg.address,
                                             list(int(value).to_bytes(reg.size, "little")), 0,
                                             garbage=([], _CORRUPT, 0))
        if result != COMM_SUCCESS:
            raise self._comm_error(f"write {name}", result, servo_id)
        # Protocol 2.0's alert bit reports a hardware alarm, not a failed write.
        packet_error = error & 0x7F if self.protocol == 2.0 else error
        if packet_error:
            raise self._servo_error(f"write {name}", error, servo_id)

    def read_register(self, servo_id: int, name: str) -> int | None:
        """Read one register of one servo; None if it did not answer."""
        reg = self.table.reg(name)
        data, result, _err = self._read(f"read {name}", servo_id, reg.address, reg.size)
        if result != COMM_SUCCESS or len(data) != reg.size:
            return None
        return int.from_bytes(bytes(data), "little")

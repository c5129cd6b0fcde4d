"""A bus of emulated Dynamixel servos on a pseudo-terminal.

``ServoEmulator`` opens a pty, hands out the slave's device path (open it
with ``dynamixel_sdk`` or ``ServoBus`` like a USB2Dynamixel) and answers on
the master side as real servos do: PING, READ, WRITE, REG_WRITE/ACTION,
SYNC_WRITE and (protocol 2.0) SYNC_READ; no status packet for broadcast
instructions; the status return level; the return delay time; checksum /
CRC checks (protocol 1.0: a bad checksum is answered with the checksum error
bit; protocol 2.0: with error number 3, CRC error).

Faults for tests and demos: :meth:`make_silent`, :meth:`corrupt_checksum`,
:meth:`set_alarm`, :meth:`close_port` (adapter unplugged),
:meth:`set_goal_enables_torque` (AX-12A firmware: a goal position switches
torque on), :meth:`move_by_hand` (a limp arm pushed somewhere).

Every received packet is logged with ``time.monotonic()`` of its last byte
(bounded deque), so a test can check exact bytes and a benchmark can tell
when the last torque-off byte arrived.

One thread serves the master fd with ``poll`` (no busy waiting).
"""

from __future__ import annotations

import collections
import errno
import os
import select
import threading
import time
import tty
from typing import Callable, Iterable

from core.io.dynamixel import emulator_protocol as proto
from core.io.dynamixel.control_tables import control_table, table_for_protocol
from core.io.dynamixel.emulator_protocol import Packet, PacketParser
from core.io.dynamixel.emulator_servo import (P1_CHECKSUM, P1_INSTRUCTION, P2_CRC, P2_DATA_LENGTH,
                                              P2_INSTRUCTION, EmulatedServo)


class ServoEmulator:
    """Emulated servos behind a pty.

    Parameters
    ----------
    protocol : int
        1 (AX-12A by default) or 2 (XM430-W350 by default).
    ids : iterable of int
        Servo IDs on the bus (default 1..18, the Bioloid).
    model : str, optional
        Servo model name (a control table in :mod:`control_tables`).
    return_delay_us : float, optional
        Return delay of every servo (default: the model's factory 500 us).
    log_size : int
        How many received packets the traffic log keeps.
    realtime : bool
        Serve from a SCHED_FIFO thread (priority 20, above the playback
        engine's) where the OS allows it: real servos are never late because
        a compiler ran, and a test or benchmark on a loaded machine should not
        see an emulator that is.
    """

    def __init__(self, protocol: int = 1, ids: Iterable[int] = range(1, 19), model: str | None = None,
                 return_delay_us: float | None = None, log_size: int = 20000, realtime: bool = False):
        protocol = int(float(protocol))
        if protocol not in (1, 2):
            raise ValueError(f"protocol must be 1 or 2, got {protocol}")
        self.protocol = protocol
        self.table = control_table(model) if model else table_for_protocol(protocol)
        if int(self.table.protocol) != protocol:
            raise ValueError(f"{self.table.model} speaks protocol {self.table.protocol}, not {protocol}")
        now = time.monotonic()
        self.servos: dict[int, EmulatedServo] = {}
        for sid in ids:
            sid = int(sid)
            if not 0 <= sid <= 252:
                raise ValueError(f"servo id {sid} is outside 0..252")
            self.servos[sid] = EmulatedServo(sid, self.table, now)
        if return_delay_us is not None:
            units = int(round(return_delay_us / self.table.return_delay_unit_us))
            if not 0 <= units <= 254:
                raise ValueError(f"return delay {return_delay_us} us is outside the register's "
                                 f"0..{254 * self.table.return_delay_unit_us:g} us")
            for s in self.servos.values():
                s._store("return_delay_time", units)
        self.received: collections.deque[Packet] = collections.deque(maxlen=log_size)
        self.replies_sent = 0
        self._lock = threading.RLock()          # servo state: emulator thread vs. test thread
        self._changed = threading.Condition(self._lock)
        self._parser = PacketParser(protocol)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)                 # no echo, no line discipline: a plain serial line
        os.set_blocking(self._master, False)
        self.device_path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._thread: threading.Thread | None = None
        self._serving = threading.Event()
        self._stopping = False
        self.port_closed = False
        self.realtime = realtime
        self.realtime_granted = False

    # --- lifecycle ------------------------------------------------------------------
    def start(self, timeout: float = 10.0) -> "ServoEmulator":
        """Start serving; returns once the serving thread waits for packets (so a client
        that opens :attr:`device_path` afterwards never races the emulator's start)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name=f"servo-emulator {self.device_path}",
                                            daemon=True)
            self._thread.start()
            if not self._serving.wait(timeout):
                raise RuntimeError(f"servo emulator on {self.device_path} did not start serving within {timeout} s")
        return self

    def stop(self) -> None:
        """Stop serving and close the pty (idempotent)."""
        self._stopping = True
        if self._wake_w >= 0:
            try:
                os.write(self._wake_w, b"x")
            except OSError:
                pass
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None
        self._close_fds()

    def _close_fds(self) -> None:
        for name in ("_master", "_slave", "_wake_r", "_wake_w"):
            fd = getattr(self, name)
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
                setattr(self, name, -1)

    def close_port(self) -> None:
        """Simulate an unplugged adapter: the pty goes away; clients get I/O errors."""
        self.port_closed = True
        self.stop()

    def __enter__(self) -> "ServoEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- fault injection --------------------------------------------------------------
    def _servo(self, servo_id: int) -> EmulatedServo:
        try:
            return self.servos[int(servo_id)]
        except KeyError:
            raise KeyError(f"no emulated servo {servo_id} (ids: {sorted(self.servos)})") from None

    def make_silent(self, servo_id: int, silent: bool = True) -> None:
        """The servo neither answers nor acts (cable cut to it)."""
        with self._lock:
            self._servo(servo_id).silent = silent

    def corrupt_checksum(self, servo_id: int, corrupt: bool = True) -> None:
        """The servo's status packets carry a wrong checksum / CRC."""
        with self._lock:
            self._servo(servo_id).corrupt_replies = corrupt

    def set_alarm(self, servo_id: int, kind: str) -> None:
        """Raise an alarm: 'overheat', 'overload', 'voltage', 'angle_limit', 'encoder', 'electrical_shock'."""
        with self._lock:
            s = self._servo(servo_id)
            s.advance(time.monotonic())
            s.set_alarm(kind)

    def clear_alarm(self, servo_id: int, kind: str | None = None) -> None:
        with self._lock:
            self._servo(servo_id).clear_alarm(kind)

    def move_by_hand(self, servo_id: int, position: int) -> None:
        """Someone moves the servo's horn to ``position`` (raw units): a limp arm pushed, or
        one that settled elsewhere under gravity. With torque on it drives back to its goal."""
        with self._lock:
            s = self._servo(servo_id)
            s.advance(time.monotonic())
            s.position = float(max(0, min(self.table.resolution - 1, int(position))))

    def set_goal_enables_torque(self, enabled: bool = True) -> None:
        """Emulate firmware where writing Goal Position also switches torque on."""
        with self._lock:
            for s in self.servos.values():
                s.goal_enables_torque = enabled

    # --- inspection ---------------------------------------------------------------------
    def torque_states(self) -> dict[int, bool]:
        with self._lock:
            now = time.monotonic()
            for s in self.servos.values():
                s.advance(now)
            return {sid: s.torque_on for sid, s in self.servos.items()}

    def register(self, servo_id: int, name: str) -> int:
        with self._lock:
            s = self._servo(servo_id)
            s.advance(time.monotonic())
            s.materialize()
            return s.get(name)

    def set_register(self, servo_id: int, name: str, value: int) -> None:
        with self._lock:
            s = self._servo(servo_id)
            s.advance(time.monotonic())
            s._store(name, value)

    def packets(self, since: float = float("-inf"), instruction: int | None = None) -> list[Packet]:
        """Received packets after ``since`` (monotonic), optionally of one instruction."""
        with self._lock:
            return [p for p in self.received
                    if p.time > since and (instruction is None or p.instruction == instruction)]

    def wait_for_packet(self, predicate: Callable[[Packet], bool], timeout: float = 1.0,
                        since: float = float("-inf")) -> Packet | None:
        """The first received packet after ``since`` matching ``predicate``, waiting up to ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                for p in self.received:
                    if p.time > since and predicate(p):
                        return p
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._changed.wait(left)

    # --- serving -------------------------------------------------------------------------
    def _serve(self) -> None:
        if self.realtime:
            from core.playback.realtime import request_realtime

            self.realtime_granted = request_realtime(20).granted
        poller = select.poll()
        poller.register(self._master, select.POLLIN)
        poller.register(self._wake_r, select.POLLIN)
        self._serving.set()
        while not self._stopping:
            timeout_ms = int(proto.STALL_S * 1000) + 1 if self._parser.pending else -1
            events = poller.poll(timeout_ms)
            now = time.monotonic()
            packets: list[Packet] = []
            for fd, ev in events:
                if fd == self._wake_r:
                    return
                if ev & select.POLLIN:
                    try:
                        data = os.read(self._master, 4096)
                    except BlockingIOError:
                        continue
                    except OSError:
                        return
                    packets.extend(self._parser.feed(data, now))
            if not events:
                packets.extend(self._parser.expire(now))
            for pkt in packets:
                self._handle(pkt)

    def _send(self, data: bytes) -> None:
        try:
            os.write(self._master, data)
            self.replies_sent += 1
        except (BlockingIOError, OSError) as exc:
            # Nobody drains the line (EAGAIN) or it is gone: a real servo just talks into the void.
            if getattr(exc, "errno", None) not in (errno.EAGAIN, errno.EIO, errno.EBADF, None):
                raise

    def _reply(self, servo: EmulatedServo, error: int, params: bytes = b"") -> None:
        if self.protocol == 1:
            pkt = proto.p1_packet(servo.servo_id, servo.status_error(error), params)
        else:
            pkt = proto.p2_status(servo.servo_id, servo.status_error(error), params)
        if servo.corrupt_replies:
            pkt = pkt[:-1] + bytes([pkt[-1] ^ 0x5A])
        delay = servo.return_delay_s
        if delay > 0:
            time.sleep(delay)
        self._send(pkt)

    def _wants_reply(self, servo: EmulatedServo, instruction: int) -> bool:
        level = servo.get("status_return_level")
        if instruction == proto.PING:
            return True
        if instruction == proto.READ:
            return level >= 1
        return level >= 2

    def _handle(self, pkt: Packet) -> None:
        with self._changed:
            self.received.append(pkt)
            self._changed.notify_all()
            # State is advanced lazily, only for the servos this packet concerns.
            if pkt.servo_id in self.servos:
                self.servos[pkt.servo_id].advance(pkt.time)
            else:
                for s in self.servos.values():
                    s.advance(pkt.time)
            replies = self._execute(pkt)
        # Replies go out after the lock so a test thread is never held up by a return delay.
        for servo, error, params in replies:
            self._reply(servo, error, params)

    def _execute(self, pkt: Packet) -> list[tuple[EmulatedServo, int, bytes]]:
        """Apply one instruction; returns the status packets to send, in order."""
        p1 = self.protocol == 1
        broadcast = pkt.servo_id == proto.BROADCAST_ID
        targets = list(self.servos.values()) if broadcast else (
            [self.servos[pkt.servo_id]] if pkt.servo_id in self.servos else [])
        targets = [s for s in targets if not s.silent]
        if not pkt.valid:
            if broadcast or not targets:
                return []
            return [(targets[0], P1_CHECKSUM if p1 else P2_CRC, b"")] if self._wants_reply(
                targets[0], proto.WRITE) else []
        inst, params = pkt.instruction, pkt.params
        if inst == proto.SYNC_WRITE:
            self._sync_write(params)
            return []
        if inst == proto.SYNC_READ and not p1:
            return self._sync_read(params)
        out = []
        for s in targets:
            error, data = self._instruction(s, inst, params)
            reply_to_broadcast = broadcast and inst == proto.PING and not p1
            if (not broadcast or reply_to_broadcast) and self._wants_reply(s, inst):
                out.append((s, error, data))
        return out

    def _instruction(self, s: EmulatedServo, inst: int, params: bytes) -> tuple[int, bytes]:
        p1 = self.protocol == 1
        if inst == proto.PING:
            if p1:
                return 0, b""
            return 0, s.get("model_number").to_bytes(2, "little") + bytes([s.get("firmware_version")])
        if inst in (proto.READ, proto.WRITE, proto.REG_WRITE):
            head = 1 if p1 else 2                 # address bytes
            needed = 2 * head if inst == proto.READ else head + 1
            if len(params) < needed:
                return (P1_INSTRUCTION if p1 else P2_DATA_LENGTH), b""
            address = params[0] if p1 else params[0] | (params[1] << 8)
            if inst == proto.READ:
                length = params[1] if p1 else params[2] | (params[3] << 8)
                data, error = s.read(address, length)
                return error, data
            data = bytes(params[head:])
            if inst == proto.WRITE:
                return s.write(address, data), b""
            return s.reg_write(address, data), b""
        if inst == proto.ACTION:
            return s.action(), b""
        return (P1_INSTRUCTION if p1 else P2_INSTRUCTION), b""

    def _sync_write(self, params: bytes) -> None:
        p1 = self.protocol == 1
        if p1:
            if len(params) < 2:
                return
            address, length, rest = params[0], params[1], params[2:]
        else:
            if len(params) < 4:
                return
            address, length, rest = params[0] | (params[1] << 8), params[2] | (params[3] << 8), params[4:]
        step = 1 + length
        for i in range(0, len(rest) - step + 1, step):
            s = self.servos.get(rest[i])
            if s is not None and not s.silent:
                s.write(address, bytes(rest[i + 1:i + step]))

    def _sync_read(self, params: bytes) -> list[tuple[EmulatedServo, int, bytes]]:
        if len(params) < 4:
            return []
        address, length = params[0] | (params[1] << 8), params[2] | (params[3] << 8)
        out = []
        for sid in params[4:]:
            s = self.servos.get(sid)
            if s is None or s.silent:
                continue
            data, error = s.read(address, length)
            out.append((s, error, data))
        return out

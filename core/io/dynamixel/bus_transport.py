"""How one call of :class:`~core.io.dynamixel.bus.ServoBus` reaches the wire (a mixin, split off by idea).

The transport layer every read and write of the bus goes through: thread
ownership of the port (:meth:`BusTransport._owned`), the translation of every
SDK failure (COMM_* result, servo error byte, pyserial exception) into one
:class:`~core.io.dynamixel.status.DynamixelError` (:meth:`BusTransport._sdk`),
and one instruction to one servo with its status packet
(:meth:`BusTransport._transact`). Separate from :mod:`core.io.dynamixel.bus`
because it is about packets and the port, not about what the bus asks of the
servos.
"""

from __future__ import annotations

import contextlib
import os
import termios
import threading
from typing import Callable

import dynamixel_sdk
import serial

from core.io.dynamixel.status import DynamixelError

COMM_SUCCESS = dynamixel_sdk.COMM_SUCCESS
_CORRUPT = dynamixel_sdk.COMM_RX_CORRUPT
_PORT_ERRORS = (serial.SerialException, OSError, termios.error)

# pyserial's words when select() said "readable" and read() then returned nothing: the
# bytes were taken by another reader of the same tty (a `core estop` verifying its stop
# beside a running `play`), or the device hung up. A port that is still there and answers
# termios is the first; up to this many in a row are missed replies, more a lost port.
_NO_DATA_TEXT = "returned no data"
MAX_TAKEN_REPLIES = 10


class BusTransport:
    """Port and packet methods of ServoBus; relies on its ``_port``, ``_ph``, ``protocol``, ``port_name``..."""

    # --- ownership -------------------------------------------------------------
    @contextlib.contextmanager
    def _owned(self):
        me = threading.current_thread()
        owner = self._owner
        if owner is None or not owner.is_alive():
            self._owner = me
        elif owner is not me:
            raise RuntimeError(f"servo bus {self.port_name} is owned by thread {owner.name!r}; "
                               f"thread {me.name!r} must not use it (call release() first)")
        if not self._io_lock.acquire(blocking=False):
            raise RuntimeError(f"servo bus {self.port_name}: overlapping calls (re-entrant use)")
        try:
            yield
        finally:
            self._io_lock.release()

    def set_latency_ms(self, latency_ms: float) -> None:
        """Change the slack on status-packet timeouts (takes effect at the next read)."""
        self.latency_ms = float(latency_ms)
        if self._port is not None:
            self._port.latency_ms = self.latency_ms

    def release(self) -> None:
        """Give up ownership: the next thread doing I/O becomes the owner."""
        self._owner = None

    @property
    def is_open(self) -> bool:
        return self._port is not None and self._port.is_open and not self.port_lost

    # --- low-level helpers --------------------------------------------------
    def _sdk(self, what: str, fn: Callable, *args, garbage=None):
        """Call an SDK function; a vanished port becomes DynamixelError(kind='port_lost').

        ``garbage`` is returned where the SDK trips over a stray packet: a
        late status packet of the same ID (the answer to an earlier request
        that timed out) is taken for the answer and indexed past its end.
        """
        if self._port is None or not self._port.is_open:
            raise DynamixelError(f"{what}: port {self.port_name} is not open", kind="port_lost")
        try:
            out = fn(*args)
            self.taken_replies = 0
            return out
        except IndexError:
            self._port.is_using = False
            if garbage is None:
                raise DynamixelError(f"{what}: garbled reply on {self.port_name}", kind="corrupt") from None
            return garbage
        except serial.SerialException as exc:
            if _NO_DATA_TEXT in str(exc) and self.taken_replies < MAX_TAKEN_REPLIES and self._port_still_there():
                self.taken_replies += 1
                self._port.is_using = False
                if garbage is None:
                    raise DynamixelError(f"{what}: the reply on {self.port_name} was taken by another reader "
                                         f"of the port ({exc})", kind="corrupt") from None
                return garbage
            self.port_lost = True
            self._port.is_using = False
            raise DynamixelError(f"{what}: port {self.port_name} lost ({exc})", kind="port_lost") from None
        except _PORT_ERRORS as exc:
            self.port_lost = True
            self._port.is_using = False
            raise DynamixelError(f"{what}: port {self.port_name} lost ({exc})", kind="port_lost") from None

    def _port_still_there(self) -> bool:
        """The device node exists and its open descriptor still answers termios (not hung up)."""
        ser = getattr(self._port, "ser", None)
        try:
            termios.tcgetattr(ser.fd)
            return os.path.exists(self.port_name)
        except (AttributeError, TypeError, termios.error, OSError):
            return False

    def _comm_error(self, what: str, result: int, servo_id: int | None) -> DynamixelError:
        text = self._ph.getTxRxResult(result)
        who = f"servo {servo_id}" if servo_id is not None else "broadcast"
        kind = {dynamixel_sdk.COMM_RX_TIMEOUT: "silent",
                dynamixel_sdk.COMM_RX_CORRUPT: "corrupt"}.get(result, "tx_fail")
        return DynamixelError(f"{what} ({who} on {self.port_name}): {text}", kind=kind,
                              servo_id=servo_id, comm_result=result)

    def _servo_error(self, what: str, error: int, servo_id: int) -> DynamixelError:
        return DynamixelError(f"{what} (servo {servo_id} on {self.port_name}): "
                              f"{self._ph.getRxPacketError(error)}", kind="servo_error",
                              servo_id=servo_id, servo_error=error)

    def _wire_ms(self, n_bytes: int) -> float:
        return n_bytes * 10_000.0 / self.baudrate     # 10 bits per byte

    def _header_len(self) -> int:
        return 6 if self.protocol == 1.0 else 11      # bytes of a status packet with no data

    def _transact(self, servo_id: int, instruction: int, address: int, payload: list[int],
                  reply_len: int) -> tuple[list[int], int, int]:
        """One instruction to one servo and its status packet: (data, comm result, error byte).

        Built and parsed by the SDK (``txPacket`` / ``rxPacket``), but the
        reply must be from ``servo_id`` AND carry ``reply_len`` data bytes.
        The SDK's own ``readTxRx`` checks only the ID, so a late answer to an
        earlier request (say a write's empty status packet) is read as data
        (its checksum byte becomes the value); here such strays are skipped
        and the real answer awaited until the timeout.
        """
        ph, port = self._ph, self._port
        if self.protocol == 1.0:
            tx = [0, 0, servo_id, len(payload) + 3, instruction, address] + payload + [0]
        else:
            n = len(payload) + 5
            tx = [0, 0, 0, 0, servo_id, n & 0xFF, n >> 8, instruction, address & 0xFF, address >> 8] + payload + [0, 0]
        result = ph.txPacket(port, tx)
        if result != COMM_SUCCESS:
            port.is_using = False
            return [], result, 0
        port.setPacketTimeout(self._header_len() + reply_len)
        while True:
            if self.protocol == 1.0:
                rx, result = ph.rxPacket(port)
            else:
                rx, result = ph.rxPacket(port, False)
            if result != COMM_SUCCESS:
                return [], result, 0
            if self.protocol == 1.0:
                if rx[2] == servo_id and rx[3] == reply_len + 2:
                    return list(rx[5:5 + reply_len]), result, rx[4]
            elif rx[4] == servo_id and (rx[5] | (rx[6] << 8)) == reply_len + 4:
                return list(rx[9:9 + reply_len]), result, rx[8]

    def _read(self, what: str, servo_id: int, address: int, length: int) -> tuple[list[int], int, int]:
        payload = [length] if self.protocol == 1.0 else [length & 0xFF, length >> 8]
        with self._owned():
            return self._sdk(what, self._transact, int(servo_id), dynamixel_sdk.INST_READ, address,
                             payload, length, garbage=([], _CORRUPT, 0))

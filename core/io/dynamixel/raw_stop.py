"""The torque-off broadcast written straight to a serial port, with the standard library only.

Two callers need a torque-off that does not go through ``dynamixel_sdk``'s
port object:

- ``python -m core estop`` must reach the bus fast: importing numpy and the
  SDK costs most of a second, so the broadcast goes out first, from here, and
  the read-back (which needs the SDK) comes after;
- the engine watchdog must reach the bus while the engine thread that owns the
  SDK port is stuck (:meth:`DynamixelSink.emergency_torque_off`).

The packet is one Dynamixel WRITE of 0 to Torque Enable at the broadcast ID
(protocol 1.0: ``FF FF FE 04 03 18 00 E2`` for the AX-12A), framed here in a
few lines (importing even ``dataclasses`` costs ``estop`` time before its
broadcast); a test checks the bytes against the emulator's framing
(:mod:`core.io.dynamixel.emulator_protocol`) and the SDK's. One ``write()``
call carries the whole packet: Linux serialises ``write()`` calls on a tty,
so it never interleaves with another thread's or process's packet.
"""

from __future__ import annotations

import os
import termios
import time

BROADCAST_ID = 0xFE
WRITE = 0x03

#: Torque Enable register per protocol for the models we drive (AX-12A: 24, XM430: 64);
#: checked against the control tables by a test.
TORQUE_ENABLE_ADDRESS = {1: 24, 2: 64}


def torque_off_packet(protocol: int, address: int | None = None) -> bytes:
    """The broadcast WRITE ``Torque Enable = 0`` for ``protocol`` (1 or 2)."""
    protocol = int(float(protocol))
    address = TORQUE_ENABLE_ADDRESS[protocol] if address is None else int(address)
    if protocol == 1:      # FF FF ID LEN INST PARAMS CHK, CHK = ~(ID + LEN + INST + PARAMS)
        body = bytes([BROADCAST_ID, 4, WRITE, address, 0])
        return b"\xff\xff" + body + bytes([~sum(body) & 0xFF])
    if protocol == 2:      # FF FF FD 00 ID LEN_L LEN_H INST PARAMS CRC_L CRC_H (nothing to stuff here)
        head = bytes([0xFF, 0xFF, 0xFD, 0x00, BROADCAST_ID, 6, 0, WRITE, address & 0xFF, address >> 8, 0])
        crc = _crc16(head)
        return head + bytes([crc & 0xFF, crc >> 8])
    raise ValueError(f"protocol must be 1 or 2, got {protocol!r}")


def _crc16(data: bytes) -> int:
    """Dynamixel protocol 2.0 CRC-16 (polynomial 0x8005, MSB first, initial 0), bit by bit."""
    crc = 0
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def has_termios_speed(baudrate: int) -> bool:
    """Whether the port can be set to ``baudrate``: a positive rate with a termios constant.

    ``B0`` exists but is no speed: it hangs the line up (drops DTR).
    """
    return baudrate > 0 and hasattr(termios, f"B{baudrate}")


def open_port(path: str, baudrate: int) -> int:
    """Open ``path`` for writing, raw at ``baudrate``; returns the file descriptor.

    A port another process already drives at that baud rate keeps its
    settings untouched (the tty's settings are shared by every open file).

    Raises
    ------
    OSError
        The port cannot be opened or configured (also not a tty, such as
        ``/dev/null`` or a regular file: nothing is written to it then).
    """
    if not has_termios_speed(int(baudrate)):
        raise OSError(f"baud rate {baudrate} has no termios speed on this system")
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        _make_raw(fd, getattr(termios, f"B{int(baudrate)}"))
    except termios.error as exc:
        os.close(fd)
        # termios.error is no OSError: re-raised as one, so callers catch one type.
        errno, text = exc.args if len(exc.args) == 2 else (None, str(exc))
        raise OSError(errno, f"{text} (not a serial port?)", path) from None
    except BaseException:
        os.close(fd)
        raise
    return fd


def _make_raw(fd: int, speed: int) -> None:
    """Set ``fd`` raw (cfmakeraw) at ``speed`` unless it already is; raises termios.error on a non-tty."""
    attrs = termios.tcgetattr(fd)
    if attrs[4] != speed or attrs[5] != speed or attrs[3] & termios.ICANON:
        # cfmakeraw: no echo, no line discipline, 8N1, then the speed.
        attrs[0] &= ~(termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP | termios.INLCR
                      | termios.IGNCR | termios.ICRNL | termios.IXON)
        attrs[1] &= ~termios.OPOST
        attrs[2] = (attrs[2] & ~(termios.CSIZE | termios.PARENB | termios.CSTOPB)) | termios.CS8 \
            | termios.CLOCAL | termios.CREAD
        attrs[3] &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(fd, termios.TCSANOW, attrs)


def write_packet(fd: int, packet: bytes, timeout_s: float = 0.05) -> None:
    """Write ``packet`` in one ``write()``, waiting up to ``timeout_s`` for room in the port's buffer.

    No ``tcdrain``: on a pty it waits for the other side to read, which a
    stuck peer never does; the bytes are in the driver's queue on return.

    Raises
    ------
    OSError
        The port is gone, or it did not take the packet in time.
    """
    end = time.monotonic() + timeout_s
    while True:
        try:
            n = os.write(fd, packet)
        except BlockingIOError:
            n = 0
        if n == len(packet):
            break
        if n:
            raise OSError(f"the port took {n} of {len(packet)} bytes")
        if time.monotonic() > end:
            raise OSError(f"the port did not take the packet within {timeout_s * 1e3:.0f} ms")
        time.sleep(0.0005)


def _speed_number(constant: int) -> int | None:
    """The baud rate of a termios speed constant (``termios.B57600`` -> 57600), or None."""
    for name in dir(termios):
        if name.startswith("B") and name[1:].isdigit() and getattr(termios, name) == constant:
            return int(name[1:])
    return None


def send_at_speeds(path: str, baudrates: list[int], packets: list[bytes],
                   current_first: bool = True) -> tuple[float, list[int]]:
    """Write ``packets`` at each speed in turn (the port's current one first), then restore its settings.

    For a stop whose bus speed is not known (``estop`` without ``--robot``): a program
    driving the robot has set the port to the robot's speed, so that speed goes first;
    then each of ``baudrates``. Between speeds it waits for the packets to leave the
    wire (their bits at that speed, plus 3 ms). The port's settings are put back as
    they were, so the program driving it reads its servos again (and its torque check
    sees the stop).

    Parameters
    ----------
    path : str
        The serial device.
    baudrates : list of int
        Speeds with a termios constant (:func:`has_termios_speed`).
    packets : list of bytes
        Written at every speed, 1 ms apart.
    current_first : bool
        Also write at the port's current speed, first.

    Returns
    -------
    tuple
        ``time.monotonic()`` just after the first packet was written, and the
        speeds written at, in order.

    Raises
    ------
    OSError
        The port cannot be opened, configured or written.
    """
    for baud in baudrates:
        if not has_termios_speed(int(baud)):
            raise OSError(f"baud rate {baud} has no termios speed on this system")
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        try:
            original = termios.tcgetattr(fd)
        except termios.error as exc:
            errno, text = exc.args if len(exc.args) == 2 else (None, str(exc))
            raise OSError(errno, f"{text} (not a serial port?)", path) from None
        speeds: list[int] = []
        current = _speed_number(original[4])
        if current_first and current and has_termios_speed(current):
            speeds.append(current)
        speeds += [int(b) for b in baudrates if int(b) not in speeds]
        sent = None
        try:
            for baud in speeds:
                _make_raw(fd, getattr(termios, f"B{baud}"))
                for k, packet in enumerate(packets):
                    if k:
                        time.sleep(0.001)
                    write_packet(fd, packet)
                    if sent is None:
                        sent = time.monotonic()
                # the bytes must be on the wire before the speed changes under them
                time.sleep(sum(len(p) for p in packets) * 10.0 / baud + 0.003)
        finally:
            termios.tcsetattr(fd, termios.TCSANOW, original)
    finally:
        os.close(fd)
    return sent, speeds


class PreservedPortSettings:
    """``with PreservedPortSettings(path):`` puts the port's termios settings back as they were on exit.

    The tty's settings are shared by every program that has it open: a read-back at
    another speed would leave the program driving the robot talking at the wrong one.
    A port that cannot be read (not a tty) is left alone.
    """

    def __init__(self, path: str):
        self.path = path
        self._fd: int | None = None
        self._attrs = None

    def __enter__(self) -> "PreservedPortSettings":
        try:
            self._fd = os.open(self.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
            self._attrs = termios.tcgetattr(self._fd)
        except (OSError, termios.error):
            if self._fd is not None:
                os.close(self._fd)
            self._fd = None
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is None:
            return
        try:
            termios.tcsetattr(self._fd, termios.TCSANOW, self._attrs)
        except termios.error:
            pass
        finally:
            os.close(self._fd)


def broadcast_torque_off(path: str, baudrate: int, protocol: int, address: int | None = None,
                         repeats: int = 1) -> float:
    """Open ``path``, write the torque-off broadcast ``repeats`` times (1 ms apart), close.

    Returns
    -------
    float
        ``time.monotonic()`` just after the first packet was written.
    """
    return send_packets(path, baudrate, [torque_off_packet(protocol, address)] * max(1, repeats))


def send_packets(path: str, baudrate: int, packets: list[bytes]) -> float:
    """Open ``path``, write each packet (1 ms apart, one ``write()`` each), close.

    Parameters
    ----------
    path : str
        The serial device.
    baudrate : int
        Its speed (a port already at that speed is left as it is).
    packets : list of bytes
        At least one; e.g. the torque-off broadcast of each protocol when the
        bus's protocol is not known.

    Returns
    -------
    float
        ``time.monotonic()`` just after the first packet was written.

    Raises
    ------
    OSError
        The port cannot be opened, configured or written.
    """
    fd = open_port(path, baudrate)
    try:
        write_packet(fd, packets[0])
        sent = time.monotonic()
        for packet in packets[1:]:
            time.sleep(0.001)       # a gap, as between repeats: one packet ends before the next starts
            write_packet(fd, packet)
    finally:
        os.close(fd)
    return sent

"""Serial ports: listing (pyserial) and the SDK port handler we use.

:class:`BusPortHandler` is the SDK's own ``PortHandler`` with three changes
that keep a real-time loop from stalling, everything else (packet building,
parsing, checksums) stays the SDK's:

- short receive timeouts: the SDK waits ``2 * 16 ms + 2 ms`` for every status
  packet (its USB latency-timer constant); we wait the packet's wire time, the
  servo's return delay and ``latency_ms`` (default 3 ms), so a silent servo
  costs one tick's spare time, not four ticks;
- a write timeout (pyserial's default is to block forever when nobody drains
  the line: a wedged adapter would hang the loop);
- while a status packet is awaited, ``readPort`` waits in ``select`` (GIL
  released, no CPU) up to 1 ms for bytes instead of spinning on a zero-timeout
  read, which would starve every other Python thread of the process.
"""

from __future__ import annotations

import select
from dataclasses import dataclass

import dynamixel_sdk

# Baud rates PortHandler accepts (anything else makes setBaudRate fail).
SDK_BAUDRATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                 1000000, 1152000, 2000000, 2500000, 3000000, 3500000, 4000000)


class BusPortHandler(dynamixel_sdk.PortHandler):
    """``dynamixel_sdk.PortHandler`` with short timeouts (see module docstring).

    Parameters
    ----------
    port_name : str
        Device path (``/dev/ttyUSB0``, a pty from the servo emulator, ...).
    latency_ms : float
        Slack added to every status-packet timeout, for the adapter's and the
        operating system's latency.
    write_timeout_s : float
        A write that cannot complete in this time raises (port wedged).
    """

    def __init__(self, port_name: str, latency_ms: float = 3.0, write_timeout_s: float = 0.05):
        super().__init__(port_name)
        self.latency_ms = float(latency_ms)
        self.return_delay_ms = 0.5          # AX-12A / XM430 factory default (250 x 2 us)
        self.write_timeout_s = float(write_timeout_s)

    def setupPort(self, cflag_baud):  # noqa: N802 (SDK naming)
        ok = super().setupPort(cflag_baud)
        self.ser.write_timeout = self.write_timeout_s
        return ok

    def setPacketTimeout(self, packet_length):  # noqa: N802
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (self.tx_time_per_byte * packet_length + self.return_delay_ms
                               + self.latency_ms)

    def readPort(self, length):  # noqa: N802
        ser = self.ser
        if ser.in_waiting == 0:
            remaining_ms = self.packet_timeout - self.getTimeSinceStart()
            wait_s = min(max(remaining_ms, 0.0), 1.0) / 1000.0
            select.select([ser.fileno()], [], [], wait_s)
        return ser.read(length)

    def closePort(self):  # noqa: N802
        if self.ser is not None:
            self.ser.close()
        self.is_open = False


@dataclass(frozen=True)
class SerialPortInfo:
    """One serial port as pyserial sees it."""

    device: str
    description: str
    hwid: str


def list_serial_ports() -> list[SerialPortInfo]:
    """Serial ports of this machine (USB2Dynamixel / U2D2 show as ttyUSB / ttyACM).

    Returns
    -------
    list of SerialPortInfo, sorted by device path.
    """
    from serial.tools import list_ports

    return sorted((SerialPortInfo(p.device, p.description or "", p.hwid or "")
                   for p in list_ports.comports()), key=lambda p: p.device)

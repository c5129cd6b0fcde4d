"""Per-servo status, decoded alarms, and the one error type of the bus.

Protocol 1.0 status packets carry an error byte of 7 alarm bits. Protocol 2.0
status packets carry an error number plus an "alert" bit (0x80) that says
"read Hardware Error Status (address 70)", whose bits are decoded separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.errors import ServoBusError

# Protocol 1.0 error byte (AX-12A e-Manual, "Status Packet").
P1_ERROR_BITS: dict[int, str] = {
    0x01: "voltage",
    0x02: "angle_limit",
    0x04: "overheat",
    0x08: "range",
    0x10: "checksum",
    0x20: "overload",
    0x40: "instruction",
}

# Protocol 2.0 status error numbers (low 7 bits).
P2_ERROR_NUMBERS: dict[int, str] = {
    1: "result_fail",
    2: "instruction",
    3: "crc",
    4: "data_range",
    5: "data_length",
    6: "data_limit",
    7: "access",
}
P2_ALERT_BIT = 0x80

# XM430 Hardware Error Status (address 70).
P2_HARDWARE_ERROR_BITS: dict[int, str] = {
    0x01: "voltage",
    0x04: "overheat",
    0x08: "encoder",
    0x10: "electrical_shock",
    0x20: "overload",
}

# Alarms that make the safety layer stop motion. A voltage alarm is reported
# but not fatal: a sagging supply under load is common and the servo keeps
# working; the servo's own shutdown handles the dangerous ones.
FATAL_ALARMS = frozenset({"overheat", "overload", "electrical_shock", "encoder", "silent", "port_lost"})

# Alarms that describe one packet (our mistake or line noise), not the servo.
PACKET_ALARMS = frozenset({"checksum", "instruction", "range", "crc", "result_fail",
                           "data_range", "data_length", "data_limit", "access"})


def decode_p1_error(error: int) -> tuple[str, ...]:
    """Protocol 1.0 error byte -> alarm names, in bit order."""
    return tuple(name for bit, name in P1_ERROR_BITS.items() if error & bit)


def decode_p2_error(error: int) -> tuple[str, ...]:
    """Protocol 2.0 status error byte -> alarm names (``hardware_alert`` for bit 7)."""
    out: list[str] = []
    number = error & 0x7F
    if number:
        out.append(P2_ERROR_NUMBERS.get(number, f"error_{number}"))
    if error & P2_ALERT_BIT:
        out.append("hardware_alert")
    return tuple(out)


def decode_hardware_error(status: int) -> tuple[str, ...]:
    """XM430 Hardware Error Status (address 70) -> alarm names."""
    return tuple(name for bit, name in P2_HARDWARE_ERROR_BITS.items() if status & bit)


def decode_error(protocol: float, error: int, hardware_error: int | None = None) -> tuple[str, ...]:
    """Alarms from a status packet's error byte (and XM430 hardware error status)."""
    if float(protocol) == 1.0:
        return decode_p1_error(error)
    alarms = [a for a in decode_p2_error(error) if a != "hardware_alert" or hardware_error is None]
    if hardware_error:
        alarms.extend(a for a in decode_hardware_error(hardware_error) if a not in alarms)
    return tuple(alarms)


class DynamixelError(ServoBusError):
    """A servo-bus failure with its details (still a :class:`ServoBusError`).

    Attributes
    ----------
    kind : str
        ``"port_lost"``, ``"port_open"``, ``"silent"``, ``"corrupt"``,
        ``"servo_error"``, ``"tx_fail"``, ``"misuse"``.
    servo_id : int or None
    comm_result : int or None
        The SDK's COMM_* code.
    servo_error : int or None
        The status packet's error byte.
    """

    def __init__(self, message: str, kind: str, servo_id: int | None = None,
                 comm_result: int | None = None, servo_error: int | None = None):
        super().__init__(message)
        self.kind = kind
        self.servo_id = servo_id
        self.comm_result = comm_result
        self.servo_error = servo_error


@dataclass
class ServoStatus:
    """The latest reading of one servo. NaN / None where it did not answer.

    ``load`` is a signed fraction of full torque (AX-12A present load,
    XM430 present current over stall current).
    """

    servo_id: int
    joint: str
    answered: bool = False
    read_time: float = math.nan          # time.monotonic() of the reading
    position: int | None = None          # raw servo units
    position_deg: float = math.nan       # joint frame, degrees
    speed_dps: float = math.nan
    load: float = math.nan
    voltage_v: float = math.nan
    temperature_c: float = math.nan
    torque_on: bool | None = None
    error_byte: int | None = None
    hardware_error: int | None = None
    alarms: tuple[str, ...] = ()
    misses: int = 0                      # consecutive reads without a valid answer
    first_miss_time: float = math.nan    # time.monotonic() of the first of those misses
    last_comm: str = ""                  # the SDK's text for the last failure

    @property
    def silent(self) -> bool:
        return "silent" in self.alarms

    def to_json(self) -> dict:
        """A JSON-safe dict (NaN becomes None)."""

        def num(x: float) -> float | None:
            return None if x is None or not math.isfinite(x) else round(float(x), 3)

        return {
            "id": self.servo_id, "joint": self.joint, "answered": self.answered,
            "position": self.position, "position_deg": num(self.position_deg),
            "speed_dps": num(self.speed_dps), "load": num(self.load),
            "voltage_v": num(self.voltage_v), "temperature_c": num(self.temperature_c),
            "torque_on": self.torque_on, "error_byte": self.error_byte,
            "hardware_error": self.hardware_error, "alarms": list(self.alarms),
            "misses": self.misses, "last_comm": self.last_comm,
        }

"""Control tables of the servo models we drive: the registers we use, per model.

Addresses and sizes are from the ROBOTIS e-Manual (AX-12A, protocol 1.0;
XM430-W350, protocol 2.0). Both the bus (:mod:`core.io.dynamixel.bus`) and the
emulator (:mod:`core.io.dynamixel.emulator`) read them from here, so a wrong
address would show up as a mismatch against the hand-computed packet bytes in
the tests, not be hidden by two copies agreeing.

Units are converted here too (raw register value -> physical value), because
they differ per model: AX-12A load is a 10-bit magnitude plus a direction bit,
XM430 reports a signed current.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from core.errors import ProfileError


@dataclass(frozen=True)
class Register:
    """One control-table entry: byte address, size in bytes, access."""

    address: int
    size: int
    writable: bool = True
    eeprom: bool = False     # locked while torque is on (protocol 2.0 servos)
    minimum: int = 0
    maximum: int | None = None   # None: the full range of ``size`` bytes


@dataclass(frozen=True)
class ControlTable:
    """The registers one servo model has, by name, plus its unit conversions.

    Attributes
    ----------
    registers : dict
        Register name -> :class:`Register` (only the registers we use).
    defaults : dict
        Register name -> factory value (the emulator's power-on state).
    status_start, status_length : int
        The contiguous block read for one servo's status (position, speed,
        load, voltage, temperature) in one READ / SYNC_READ.
    """

    model: str
    protocol: float
    model_number: int
    resolution: int
    range_deg: float
    rated_speed_dps: float          # no-load speed at 12 V
    speed_unit_rpm: float           # one unit of the speed registers, in rpm
    return_delay_unit_us: float     # one unit of Return Delay Time
    registers: dict[str, Register] = field(default_factory=dict)
    defaults: dict[str, int] = field(default_factory=dict)
    status_start: int = 0
    status_length: int = 0
    memory_size: int = 0

    def reg(self, name: str) -> Register:
        """The register called ``name``; KeyError names the model if absent."""
        try:
            return self.registers[name]
        except KeyError:
            raise KeyError(f"{self.model} has no register {name!r}") from None

    def has(self, name: str) -> bool:
        return name in self.registers

    # --- raw value -> physical value ----------------------------------------
    def speed_to_dps(self, raw: int) -> float:
        """Present speed register -> signed degrees per second."""
        if self.protocol == 1.0:
            magnitude = raw & 0x3FF
            sign = -1.0 if raw & 0x400 else 1.0     # bit 10: CW direction
        else:
            sign, magnitude = 1.0, _signed(raw, 32)
        return sign * magnitude * self.speed_unit_rpm * 6.0

    def dps_to_speed(self, dps: float) -> int:
        """Degrees per second -> moving speed / profile velocity register value (>= 1)."""
        value = int(round(abs(dps) / (self.speed_unit_rpm * 6.0)))
        top = self.reg("moving_speed").maximum or 1023
        return max(1, min(top, value))

    def load_fraction(self, raw: int) -> float:
        """Present load (AX) / present current (XM) -> signed fraction of full torque."""
        if self.protocol == 1.0:
            magnitude = (raw & 0x3FF) / 1023.0
            return -magnitude if raw & 0x400 else magnitude
        # XM430-W350: 2.69 mA per unit, stall current 2.3 A at 12 V.
        return _signed(raw, 16) * 2.69 / 2300.0

    def load_to_raw(self, fraction: float) -> int:
        """Signed torque fraction -> present load / present current register value."""
        fraction = max(-1.0, min(1.0, fraction))
        if self.protocol == 1.0:
            magnitude = int(round(abs(fraction) * 1023))
            return magnitude | (0x400 if fraction < 0 else 0)
        return int(round(fraction * 2300.0 / 2.69)) & 0xFFFF

    def speed_to_raw(self, dps: float) -> int:
        """Signed degrees per second -> present speed / present velocity register value."""
        units = int(round(abs(dps) / (self.speed_unit_rpm * 6.0)))
        if self.protocol == 1.0:
            return min(units, 1023) | (0x400 if dps < 0 else 0)
        return (units if dps >= 0 else -units) & 0xFFFFFFFF

    def voltage_v(self, raw: int) -> float:
        """Present (input) voltage register -> volts (0.1 V units on both models)."""
        return raw / 10.0


def _signed(raw: int, bits: int) -> int:
    raw &= (1 << bits) - 1
    return raw - (1 << bits) if raw & (1 << (bits - 1)) else raw


def _ax12a() -> ControlTable:
    r = Register
    registers = {
        "model_number": r(0, 2, writable=False),
        "firmware_version": r(2, 1, writable=False),
        "id": r(3, 1, eeprom=True, maximum=253),
        "baud_rate": r(4, 1, eeprom=True, maximum=254),
        "return_delay_time": r(5, 1, eeprom=True, maximum=254),
        "cw_angle_limit": r(6, 2, eeprom=True, maximum=1023),
        "ccw_angle_limit": r(8, 2, eeprom=True, maximum=1023),
        "temperature_limit": r(11, 1, eeprom=True, maximum=150),
        "min_voltage_limit": r(12, 1, eeprom=True, minimum=50, maximum=160),
        "max_voltage_limit": r(13, 1, eeprom=True, minimum=50, maximum=160),
        "max_torque": r(14, 2, eeprom=True, maximum=1023),
        "status_return_level": r(16, 1, eeprom=True, maximum=2),
        "alarm_led": r(17, 1, eeprom=True, maximum=127),
        "shutdown": r(18, 1, eeprom=True, maximum=127),
        "torque_enable": r(24, 1, maximum=1),
        "led": r(25, 1, maximum=1),
        "goal_position": r(30, 2, maximum=1023),
        "moving_speed": r(32, 2, maximum=1023),
        "torque_limit": r(34, 2, maximum=1023),
        "present_position": r(36, 2, writable=False),
        "present_speed": r(38, 2, writable=False),
        "present_load": r(40, 2, writable=False),
        "present_voltage": r(42, 1, writable=False),
        "present_temperature": r(43, 1, writable=False),
        "registered": r(44, 1, writable=False),
        "moving": r(46, 1, writable=False),
        "lock": r(47, 1, maximum=1),
        "punch": r(48, 2, minimum=32, maximum=1023),
    }
    defaults = {
        "model_number": 12, "firmware_version": 24, "id": 1, "baud_rate": 1,
        "return_delay_time": 250, "cw_angle_limit": 0, "ccw_angle_limit": 1023,
        "temperature_limit": 70, "min_voltage_limit": 60, "max_voltage_limit": 140,
        "max_torque": 1023, "status_return_level": 2, "alarm_led": 36, "shutdown": 36,
        "torque_enable": 0, "led": 0, "goal_position": 512, "moving_speed": 0,
        "torque_limit": 1023, "present_position": 512, "present_speed": 0,
        "present_load": 0, "present_voltage": 120, "present_temperature": 30,
        "registered": 0, "moving": 0, "lock": 0, "punch": 32,
    }
    return ControlTable(
        model="AX-12A", protocol=1.0, model_number=12, resolution=1024, range_deg=300.0,
        rated_speed_dps=684.0, speed_unit_rpm=0.111, return_delay_unit_us=2.0,
        registers=registers, defaults=defaults,
        # 24..43: torque enable, LED, compliance, goal, moving speed, torque
        # limit, present position/speed/load/voltage/temperature in one READ.
        status_start=24, status_length=20, memory_size=50,
    )


def _xm430() -> ControlTable:
    r = Register
    registers = {
        "model_number": r(0, 2, writable=False),
        "firmware_version": r(6, 1, writable=False),
        "id": r(7, 1, eeprom=True, maximum=252),
        "baud_rate": r(8, 1, eeprom=True, maximum=7),
        "return_delay_time": r(9, 1, eeprom=True, maximum=254),
        "operating_mode": r(11, 1, eeprom=True, maximum=16),
        "temperature_limit": r(31, 1, eeprom=True, maximum=100),
        "max_voltage_limit": r(32, 2, eeprom=True, minimum=95, maximum=160),
        "min_voltage_limit": r(34, 2, eeprom=True, minimum=95, maximum=160),
        "velocity_limit": r(44, 4, eeprom=True, maximum=1023),
        "max_position_limit": r(48, 4, eeprom=True, maximum=4095),
        "min_position_limit": r(52, 4, eeprom=True, maximum=4095),
        "shutdown": r(63, 1, eeprom=True, maximum=63),
        "torque_enable": r(64, 1, maximum=1),
        "led": r(65, 1, maximum=1),
        "status_return_level": r(68, 1, maximum=2),
        "registered_instruction": r(69, 1, writable=False),
        "hardware_error_status": r(70, 1, writable=False),
        "moving_speed": r(112, 4, maximum=32767),      # Profile Velocity
        "goal_position": r(116, 4, maximum=4095),
        "moving": r(122, 1, writable=False),
        "present_load": r(126, 2, writable=False),     # Present Current
        "present_speed": r(128, 4, writable=False),    # Present Velocity
        "present_position": r(132, 4, writable=False),
        "present_voltage": r(144, 2, writable=False),  # Present Input Voltage
        "present_temperature": r(146, 1, writable=False),
    }
    defaults = {
        "model_number": 1020, "firmware_version": 45, "id": 1, "baud_rate": 1,
        "return_delay_time": 250, "operating_mode": 3, "temperature_limit": 80,
        "max_voltage_limit": 160, "min_voltage_limit": 95, "velocity_limit": 200,
        "max_position_limit": 4095, "min_position_limit": 0, "shutdown": 52,
        "torque_enable": 0, "led": 0, "status_return_level": 2,
        "registered_instruction": 0, "hardware_error_status": 0, "moving_speed": 0,
        "goal_position": 2048, "moving": 0, "present_load": 0, "present_speed": 0,
        "present_position": 2048, "present_voltage": 120, "present_temperature": 30,
    }
    return ControlTable(
        model="XM430-W350", protocol=2.0, model_number=1020, resolution=4096, range_deg=360.0,
        rated_speed_dps=276.0, speed_unit_rpm=0.229, return_delay_unit_us=2.0,
        registers=registers, defaults=defaults,
        # 126..146: present current, velocity, position, (trajectories),
        # input voltage, temperature in one SYNC_READ.
        status_start=126, status_length=21, memory_size=147,
    )


CONTROL_TABLES: dict[str, ControlTable] = {t.model: t for t in (_ax12a(), _xm430())}

# Alternative spellings seen in profiles.
_ALIASES = {"AX12A": "AX-12A", "AX-12": "AX-12A", "AX12": "AX-12A",
            "XM430": "XM430-W350", "XM430-W350-T": "XM430-W350", "XM430-W350-R": "XM430-W350"}


def control_table(model: str) -> ControlTable:
    """The control table of a servo model by name (e.g. ``"AX-12A"``).

    Raises
    ------
    ProfileError
        The model is not one we have a control table for.
    """
    name = _ALIASES.get(model.upper(), model)
    for known in CONTROL_TABLES:
        if known.upper() == name.upper():
            return CONTROL_TABLES[known]
    raise ProfileError(f"servo model {model!r} has no control table "
                       f"(known: {', '.join(CONTROL_TABLES)})")


def table_for_protocol(protocol: float) -> ControlTable:
    """The default model for a protocol: AX-12A for 1.0, XM430-W350 for 2.0."""
    return CONTROL_TABLES["AX-12A" if float(protocol) == 1.0 else "XM430-W350"]

"""One emulated servo: its control-table memory, motion, load, heat and alarms.

State is advanced lazily (``advance(now)`` before an instruction for this
servo) and written to the present-state registers only when they are read
(``materialize``), so an idle emulator costs no CPU and a Sync Write to 18
servos stays cheap. Motion: with torque on, the position moves toward
the goal at the moving-speed register (AX-12A) / profile velocity (XM430), or
at the rated no-load speed when that register is 0 ("as fast as possible").
Load rises with speed and with the holding effort; temperature follows load
with a first-order lag, so a servo that works hard warms up.
"""

from __future__ import annotations

import math

from core.io.dynamixel.control_tables import ControlTable

AMBIENT_C = 30.0
THERMAL_TAU_S = 30.0        # time constant of the temperature lag
HEAT_C_PER_LOAD = 45.0      # steady-state rise at full load
SUPPLY_V = 12.0

# Alarm kind -> (protocol 1.0 error bit, XM430 hardware-error bit)
ALARM_BITS: dict[str, tuple[int, int]] = {
    "voltage": (0x01, 0x01),
    "angle_limit": (0x02, 0),
    "overheat": (0x04, 0x04),
    "overload": (0x20, 0x20),
    "encoder": (0, 0x08),
    "electrical_shock": (0, 0x10),
}

# Packet error codes: protocol 1.0 bits / protocol 2.0 error numbers.
P1_RANGE, P1_CHECKSUM, P1_INSTRUCTION, P1_ANGLE = 0x08, 0x10, 0x40, 0x02
P2_INSTRUCTION, P2_CRC, P2_DATA_RANGE, P2_DATA_LENGTH, P2_ACCESS = 2, 3, 4, 5, 7
P2_ALERT = 0x80


class EmulatedServo:
    """Control table + physics of one servo (no I/O).

    Parameters
    ----------
    servo_id : int
    table : ControlTable
        The model's registers and units.
    now : float
        ``time.monotonic()`` at power-on.
    """

    def __init__(self, servo_id: int, table: ControlTable, now: float):
        self.table = table
        self.memory = bytearray(table.memory_size)
        # Hot paths (every packet touches them): register slots by name, and
        # which registers each byte belongs to.
        self._slots = {n: (r.address, r.address + r.size, r.size) for n, r in table.registers.items()}
        self._regs_at: list[list[tuple[str, object]]] = [[] for _ in range(table.memory_size)]
        for n, r in table.registers.items():
            for a in range(r.address, r.address + r.size):
                self._regs_at[a].append((n, r))
        self._units_per_deg = (table.resolution - 1) / table.range_deg
        self._p1 = table.protocol == 1.0
        for name, value in table.defaults.items():
            self._store(name, value)
        self._store("id", servo_id)
        self.position = float(self.get("present_position"))
        self.temperature = AMBIENT_C
        self.last_update = now
        self.forced_alarms: set[str] = set()
        self.pending_write: tuple[int, bytes] | None = None
        self.silent = False
        self.corrupt_replies = False
        self.goal_enables_torque = False
        self.velocity = self.load = 0.0
        self._alarms: set[str] = set()

    # --- registers ---------------------------------------------------------------
    @property
    def servo_id(self) -> int:
        return self.memory[self._slots["id"][0]]

    def get(self, name: str) -> int:
        start, end, _size = self._slot(name)
        return int.from_bytes(self.memory[start:end], "little")

    def _store(self, name: str, value: int) -> None:
        start, end, size = self._slot(name)
        self.memory[start:end] = (int(value) & ((1 << (8 * size)) - 1)).to_bytes(size, "little")

    def _slot(self, name: str) -> tuple[int, int, int]:
        try:
            return self._slots[name]
        except KeyError:
            raise KeyError(f"{self.table.model} has no register {name!r}") from None

    @property
    def return_delay_s(self) -> float:
        return self.get("return_delay_time") * self.table.return_delay_unit_us * 1e-6

    @property
    def torque_on(self) -> bool:
        return bool(self.get("torque_enable"))

    # --- alarms ---------------------------------------------------------------------
    def active_alarms(self) -> set[str]:
        alarms = set(self.forced_alarms)
        if self.temperature > self.get("temperature_limit"):
            alarms.add("overheat")
        return alarms

    def p1_error_bits(self) -> int:
        bits = 0
        for a in self.active_alarms():
            bits |= ALARM_BITS.get(a, (0, 0))[0]
        return bits

    def hardware_error_bits(self) -> int:
        bits = 0
        for a in self.active_alarms():
            bits |= ALARM_BITS.get(a, (0, 0))[1]
        return bits

    def status_error(self, packet_error: int = 0) -> int:
        """The error byte of the next status packet (packet error + alarm state)."""
        if self.table.protocol == 1.0:
            return (packet_error | self.p1_error_bits()) & 0x7F
        return (packet_error & 0x7F) | (P2_ALERT if self.hardware_error_bits() else 0)

    def _shutdown_active(self) -> bool:
        mask = self.get("shutdown")
        bits = self.p1_error_bits() if self.table.protocol == 1.0 else self.hardware_error_bits()
        return bool(bits & mask)

    # --- physics ----------------------------------------------------------------------
    def speed_limit_dps(self) -> float:
        raw = self.get("moving_speed")
        rated = self.table.rated_speed_dps
        if raw == 0:
            return rated
        return min(rated, raw * self.table.speed_unit_rpm * 6.0)

    def advance(self, now: float) -> None:
        """Move, load and heat the servo up to time ``now``."""
        dt = now - self.last_update
        if dt <= 0.0:
            return
        self.last_update = now
        alarms = self.active_alarms()
        torque = self.memory[self._slots["torque_enable"][0]]
        if torque and alarms and self._shutdown_active():
            self._store("torque_enable", 0)       # the servo's own alarm shutdown
            torque = 0
        velocity = load = 0.0
        goal = self.get("goal_position")
        if torque:
            error = goal - self.position
            step = self.speed_limit_dps() * self._units_per_deg * dt
            if abs(error) > step:
                self.position += math.copysign(step, error)
                velocity = math.copysign(self.speed_limit_dps(), error)
            else:
                self.position = float(goal)
            load = math.copysign(0.08 + 0.6 * abs(velocity) / self.table.rated_speed_dps, error or 1.0)
        if "overload" in alarms:
            load = math.copysign(1.0, load or 1.0)
        if "overheat" not in self.forced_alarms:
            target_c = AMBIENT_C + HEAT_C_PER_LOAD * abs(load)
            self.temperature += (target_c - self.temperature) * (1.0 - math.exp(-dt / THERMAL_TAU_S))
        self.velocity, self.load, self._alarms = velocity, load, alarms

    def materialize(self) -> None:
        """Write the present-state registers from the physics state (before a READ)."""
        t, load, alarms = self.table, self.load, self._alarms
        self._store("present_position", max(0, min(t.resolution - 1, int(round(self.position)))))
        self._store("present_speed", t.speed_to_raw(self.velocity))
        self._store("present_load", t.load_to_raw(load))
        volts = SUPPLY_V - 0.4 * abs(load) - (4.0 if "voltage" in alarms else 0.0)
        self._store("present_voltage", int(round(volts * 10)))
        self._store("present_temperature", int(round(self.temperature)))
        self._store("moving", int(self.velocity != 0.0))
        if not self._p1:
            self._store("hardware_error_status", self.hardware_error_bits() if alarms else 0)

    def set_alarm(self, kind: str) -> None:
        if kind not in ALARM_BITS:
            raise ValueError(f"unknown alarm {kind!r} (one of {', '.join(ALARM_BITS)})")
        self.forced_alarms.add(kind)
        if kind == "overheat":
            self.temperature = self.get("temperature_limit") + 5.0

    def clear_alarm(self, kind: str | None = None) -> None:
        if kind is None:
            self.forced_alarms.clear()
        else:
            self.forced_alarms.discard(kind)
        if "overheat" not in self.forced_alarms:
            self.temperature = min(self.temperature, AMBIENT_C + 10.0)

    # --- instructions ---------------------------------------------------------------
    def read(self, address: int, length: int) -> tuple[bytes, int]:
        """(data, packet error) of a READ."""
        if length < 1 or address + length > len(self.memory):
            return b"", (P1_RANGE if self.table.protocol == 1.0 else P2_ACCESS)
        self.materialize()
        return bytes(self.memory[address:address + length]), 0

    def write(self, address: int, data: bytes) -> int:
        """Apply a WRITE; returns the packet error (0: done). Nothing is written on error."""
        p1 = self.table.protocol == 1.0
        if not data or address + len(data) > len(self.memory):
            return P1_RANGE if p1 else P2_ACCESS
        end = address + len(data)
        touched = list({n: r for a in range(address, end) for n, r in self._regs_at[a]}.items())
        for name, reg in touched:
            if not reg.writable:
                return P1_RANGE if p1 else P2_ACCESS
            if reg.eeprom and not p1 and self.torque_on:
                return P2_ACCESS           # XM430: EEPROM is locked while torque is on
        for name, reg in touched:
            if reg.address >= address and reg.address + reg.size <= end:
                value = int.from_bytes(data[reg.address - address:reg.address - address + reg.size], "little")
                top = reg.maximum if reg.maximum is not None else (1 << (8 * reg.size)) - 1
                if not (reg.minimum <= value <= top):
                    return P1_RANGE if p1 else P2_DATA_RANGE
                if name == "goal_position" and p1 and not (
                        self.get("cw_angle_limit") <= value <= self.get("ccw_angle_limit")):
                    return P1_ANGLE
                if name == "torque_enable" and value == 1 and self._shutdown_active():
                    return 0                # ignored while the alarm shutdown holds
        torque_was = self.torque_on
        self.memory[address:end] = data
        goal = self.table.reg("goal_position")
        if self.goal_enables_torque and address < goal.address + goal.size and goal.address < end:
            self._store("torque_enable", 1)
        if self.torque_on and not torque_was:
            # Torque on holds where the servo is, not where an old goal was.
            if not (address <= goal.address < end):
                self._store("goal_position", int(round(self.position)))
        return 0

    def reg_write(self, address: int, data: bytes) -> int:
        if address + len(data) > len(self.memory):
            return P1_RANGE if self.table.protocol == 1.0 else P2_ACCESS
        self.pending_write = (address, bytes(data))
        if self.table.has("registered"):
            self._store("registered", 1)
        if self.table.has("registered_instruction"):
            self._store("registered_instruction", 1)
        return 0

    def action(self) -> int:
        if self.pending_write is None:
            return P1_INSTRUCTION if self.table.protocol == 1.0 else 0
        address, data = self.pending_write
        self.pending_write = None
        for name in ("registered", "registered_instruction"):
            if self.table.has(name):
                self._store(name, 0)
        return self.write(address, data)

"""Status reading of :class:`~core.io.dynamixel.bus.ServoBus` (a mixin, split off by idea).

Protocol 1.0 has no Sync Read: one servo's status block (one READ) per
:meth:`StatusReading.poll_status_step`, round robin, only when it fits the
caller's time budget, so status polling never delays the next goal write.
Protocol 2.0: one Sync Read of as many servos as fit the budget.
"""

from __future__ import annotations

import math
import time
from typing import Iterable

import dynamixel_sdk
import numpy as np

from core.io.dynamixel.status import DynamixelError, ServoStatus, decode_error

COMM_SUCCESS = dynamixel_sdk.COMM_SUCCESS
_CORRUPT = dynamixel_sdk.COMM_RX_CORRUPT


class StatusReading:
    """Status methods of ServoBus; relies on its ``_read``, ``_sdk``, ``_owned``, ``table``..."""
    def _field(self, data: list[int] | bytes, name: str) -> int | None:
        if not self.table.has(name):
            return None
        reg = self.table.reg(name)
        off = reg.address - self.table.status_start
        if off < 0 or off + reg.size > len(data):
            return None
        return int.from_bytes(bytes(data[off:off + reg.size]), "little")

    def _joint_deg(self, servo_id: int, position: int) -> float:
        k = self.ids.index(servo_id)
        vec = np.full(len(self.ids), float(self.table.resolution // 2))
        vec[k] = position
        return float(self.profile.positions_to_degrees(vec)[k])

    def _record(self, servo_id: int, result: int, error: int, data, now: float) -> ServoStatus:
        """Update the status of one servo from one reply (or from its absence)."""
        st = self.statuses[servo_id]
        st.read_time = now
        self.reads += 1
        if result != COMM_SUCCESS or len(data) < self.table.status_length:
            self.read_misses += 1
            if st.misses == 0:
                st.first_miss_time = now
            st.misses += 1
            st.answered = False
            st.last_comm = self._ph.getTxRxResult(result)
            st.position = None
            for name in ("position_deg", "speed_dps", "load", "voltage_v", "temperature_c"):
                setattr(st, name, math.nan)
            st.error_byte = None
            if (st.misses >= self.silent_after and now - st.first_miss_time >= self.silent_after_s
                    and "silent" not in st.alarms):
                st.alarms = st.alarms + ("silent",)
            return st
        hardware = None
        if self.protocol == 2.0 and error & 0x80:
            hardware = self.read_register(servo_id, "hardware_error_status")
        t = self.table
        st.answered, st.misses, st.last_comm = True, 0, ""
        st.error_byte, st.hardware_error = int(error), hardware
        st.position = self._field(data, "present_position")
        st.position_deg = self._joint_deg(servo_id, st.position)
        st.speed_dps = t.speed_to_dps(self._field(data, "present_speed"))
        st.load = t.load_fraction(self._field(data, "present_load"))
        st.voltage_v = t.voltage_v(self._field(data, "present_voltage"))
        st.temperature_c = float(self._field(data, "present_temperature"))
        torque = self._field(data, "torque_enable")
        if torque is not None:
            st.torque_on = bool(torque)
        st.alarms = decode_error(self.protocol, error, hardware)
        return st

    def read_status(self, servo_id: int) -> ServoStatus:
        """Read one servo's status block (one READ); never raises for a silent servo."""
        t = self.table
        data, result, error = self._read("status read", servo_id, t.status_start, t.status_length)
        return self._record(int(servo_id), result, error, data, time.monotonic())

    def sync_read_status(self, ids: Iterable[int] | None = None) -> dict[int, ServoStatus]:
        """Protocol 2.0: read the status block of ``ids`` with ONE Sync Read.

        The SDK's ``GroupSyncRead.rxPacket`` stops at the first servo that
        does not answer and drops every error byte, so the replies are
        collected here with the SDK's own packet parser instead.
        """
        if self.protocol != 2.0:
            raise DynamixelError("Sync Read needs protocol 2.0 (AX-12A servos are read one by one)",
                                 kind="misuse")
        ids = list(self.ids if ids is None else ids)
        t = self.table
        reader = dynamixel_sdk.GroupSyncRead(self._port, self._ph, t.status_start, t.status_length)
        for sid in ids:
            reader.addParam(sid)
        replies: dict[int, tuple[int, list[int]]] = {}
        with self._owned():
            result = self._sdk("status sync read", reader.txPacket)
            if result != COMM_SUCCESS:
                raise self._comm_error("status sync read", result, None)
            per_servo = self._wire_ms(self._header_len() + 1 + t.status_length) + self._port.return_delay_ms
            self._port.setPacketTimeoutMillis(len(ids) * per_servo + self.latency_ms)
            last = COMM_SUCCESS
            while len(replies) < len(ids):
                rx, last = self._sdk("status sync read", self._ph.rxPacket, self._port, False,
                                     garbage=([], _CORRUPT))
                if last != COMM_SUCCESS:
                    break
                sid = rx[4]
                if sid in ids and (rx[5] | (rx[6] << 8)) == t.status_length + 4:   # skip strays
                    replies[sid] = (rx[8], rx[9:9 + t.status_length])
        now = time.monotonic()
        out = {}
        for sid in ids:
            err, data = replies.get(sid, (0, []))
            out[sid] = self._record(sid, COMM_SUCCESS if sid in replies else last or
                                    dynamixel_sdk.COMM_RX_TIMEOUT, err, data, now)
        return out

    def read_all_status(self) -> dict[int, ServoStatus]:
        """Every profile servo: one Sync Read (2.0) or one READ each (1.0)."""
        if self.protocol == 2.0:
            return self.sync_read_status()
        return {sid: self.read_status(sid) for sid in self.ids}

    def status_read_cost_s(self, n_servos: int = 1) -> float:
        """Worst-case bus time of reading ``n_servos`` status blocks (timeout included)."""
        t = self.table
        request = (8 if self.protocol == 1.0 else 14 + n_servos)
        reply = self._header_len() + (0 if self.protocol == 1.0 else 1) + t.status_length
        delay = self._port.return_delay_ms if self._port is not None else 0.5
        return (self._wire_ms(request) + n_servos * (self._wire_ms(reply) + delay) + self.latency_ms) / 1000.0

    def poll_status_step(self, budget_s: float) -> list[ServoStatus]:
        """Read as much status as fits in ``budget_s`` seconds, never more.

        Protocol 1.0: at most one servo (round robin; a servo that just
        missed is retried first so a silent one is flagged within
        ``silent_after`` steps). Protocol 2.0: one Sync Read of as many
        servos as fit. Returns the statuses read (empty if nothing fit).
        """
        if self.protocol == 1.0:
            if budget_s < self.status_read_cost_s(1):
                return []
            if self._retry_id is not None:
                sid = self._retry_id
            else:
                sid = self.ids[self._poll_next % len(self.ids)]
                self._poll_next += 1
            st = self.read_status(sid)
            self._retry_id = sid if (not st.answered and not st.silent) else None
            return [st]
        n = len(self.ids)
        while n > 0 and self.status_read_cost_s(n) > budget_s:
            n -= 1
        if n == 0:
            return []
        start = self._poll_next % len(self.ids)
        chunk = [self.ids[(start + i) % len(self.ids)] for i in range(n)]
        self._poll_next += n
        return list(self.sync_read_status(chunk).values())

    def torque_check_step(self) -> ServoStatus | None:
        """Before a goal write: read one servo, round robin, so torque that went off is seen first.

        Protocol 1.0: that servo's whole status block (torque enable is its
        first byte; the same read :meth:`poll_status_step` would do).
        Protocol 2.0: its Torque Enable register (the X-series status block
        does not hold it). Returns the servo's status, or None when the
        protocol-2.0 read got no answer (not counted: the status reads count).
        """
        if self.protocol == 1.0:
            return self.poll_status_step(float("inf"))[0]
        sid = self.ids[self._torque_next % len(self.ids)]
        self._torque_next += 1
        reg = self.table.reg("torque_enable")
        data, result, error = self._read("torque read", sid, reg.address, reg.size)
        if result != COMM_SUCCESS or len(data) != reg.size:
            return None
        st = self.statuses[sid]
        st.torque_on = bool(data[0])
        return st

    def measured_deg(self) -> np.ndarray:
        """Last read joint angles in degrees, shape (n_joints,); NaN where unknown."""
        return np.array([self.statuses[sid].position_deg for sid in self.ids])

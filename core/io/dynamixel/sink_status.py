"""The status side of :class:`~core.io.dynamixel.sink.DynamixelSink` (a mixin, split off by idea).

What the sink has read is kept here and shown from here: :meth:`StatusPublishing._publish`
turns each servo reading into its published entry (a missed read keeps the last
reading on show, with a note), :meth:`StatusPublishing.status` assembles the
:class:`~core.playback.sink.SinkStatus` from those entries with no I/O (any
thread), :meth:`StatusPublishing._check_torque` raises the ``torque_lost`` latch
and :meth:`StatusPublishing._mark_port_lost` records a lost port. The bus
traffic and the goal path stay in :mod:`core.io.dynamixel.sink`; this is what
the engine and the GUI see of it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from core.io.dynamixel.status import FATAL_ALARMS, PACKET_ALARMS, DynamixelError, ServoStatus
from core.playback.sink import Alarm, SinkStatus


class StatusPublishing:
    """Status methods of DynamixelSink; relies on its ``_lock``, ``_shown``, ``_published``,
    ``_miss_notes``, ``_port_alarm``, ``_torque_lost``, ``profile``, ``bus``..."""

    def status(self) -> SinkStatus:
        """The latest readings (no I/O; safe from any thread)."""
        with self._lock:
            published = dict(self._published)
            notes = dict(self._miss_notes)
            alarms: list[Alarm] = [] if self._port_alarm is None else [self._port_alarm]
            connected, torque_on, lost = self._connected, self._torque_on and self._torque_lost is None, self._torque_lost
            writes, last_t, missed = self._writes, self._last_write_s, self._missed_reads
        measured = np.full(len(self.profile.joints), np.nan)
        servos = {}
        for k, sid in enumerate(self.profile.servo_ids):
            entry = published.get(sid)
            if entry is None:
                continue
            measured[k], servos[str(sid)], servo_alarms = entry
            alarms += servo_alarms
        for sid, note in notes.items():
            alarms.append(Alarm(source=f"servo {sid}", kind="missed_read", message=note, fatal=False))
        detail = {"port": self.bus.port_name, "protocol": self.bus.protocol,
                  "model": self.bus.table.model, "writes": writes, "last_write_t": last_t,
                  "missed_reads": missed, "servos": servos}
        if lost:
            detail["torque_off_reason"] = lost
        return SinkStatus(connected=connected, torque_on=torque_on, measured_deg=measured,
                          alarms=alarms, detail=detail)

    def _check_torque(self, st: ServoStatus) -> None:
        """Torque read off while this sink had it on: latch-worthy (see :mod:`core.io.dynamixel.sink`)."""
        if not st.answered or st.torque_on is not False:
            return
        own = [a for a in st.alarms if a in FATAL_ALARMS]
        why = (f"the servo's own alarm shutdown ({', '.join(own)})" if own else
               "switched off outside this program (an external emergency stop), or the servo lost power")
        msg = f"servo {st.servo_id} ({st.joint}) reads torque OFF although it was on: {why}; no goal sent"
        with self._lock:
            self._torque_lost = msg
        raise DynamixelError(msg, kind="torque_lost", servo_id=st.servo_id)

    def _publish(self, read: list[ServoStatus], t: float | None) -> None:
        """Show what was read; a missed read keeps the servo's last reading, with a note.

        Each servo's entry (angle, JSON row, alarms) is made here, once per reading,
        so :meth:`status` (every tick, and the GUI) only assembles them.
        """
        with self._lock:
            for st in read:
                prev = self._shown.get(st.servo_id)
                if st.answered or st.silent or prev is None or not prev.answered:
                    shown = dataclasses.replace(st)
                    if st.answered or st.silent:
                        self._miss_notes.pop(st.servo_id, None)
                else:
                    shown = dataclasses.replace(prev, misses=st.misses, last_comm=st.last_comm)
                self._shown[st.servo_id] = shown
                self._published[st.servo_id] = (shown.position_deg, shown.to_json(), [
                    Alarm(source=f"servo {st.servo_id}", kind=kind, fatal=kind in FATAL_ALARMS,
                          message=_alarm_text(shown, kind)) for kind in shown.alarms if kind not in PACKET_ALARMS])
                if not st.answered and not st.silent:
                    self._missed_reads += 1
                    self._miss_notes[st.servo_id] = (f"servo {st.servo_id} ({st.joint}) missed a status read "
                                                     f"({st.last_comm or 'no reply'}); last reading kept")
            if t is not None:
                self._writes += 1
                self._last_write_s = t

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

"""Patient reads of every servo for :class:`~core.io.dynamixel.sink.DynamixelSink` (a mixin, split off by idea).

At :meth:`~core.io.dynamixel.sink.DynamixelSink.open` and before a re-arm the
sink pings and reads each profile servo with the longer reply timeouts of its
``open_waits_ms`` (not time-critical), unlike the per-tick reads that must fit
``tick_budget_s``. :meth:`ServoSurvey._silent_servos` finds the servos that
answer no ping (and tells a silent bus from one silent servo quickly);
:meth:`ServoSurvey._read_every_servo` reads and publishes every servo once;
:meth:`ServoSurvey._wrong_servos` finds the servos that are not the profile's model
or are not set up to hold a goal position.
"""

from __future__ import annotations

from core.io.dynamixel.status import DynamixelError, ServoStatus

#: Protocol-2 operating modes (Operating Mode register), by value; only position control holds a goal.
OPERATING_MODES = {0: "current control", 1: "velocity control", 3: "position control",
                   4: "extended position control", 5: "current-based position control", 16: "PWM control"}
POSITION_CONTROL = 3


class ServoSurvey:
    """Open-time survey methods of DynamixelSink; relies on its ``bus``, ``profile``,
    ``open_waits_ms`` and ``_publish`` (:class:`~core.io.dynamixel.sink_status.StatusPublishing`)."""

    def _silent_servos(self) -> list[int]:
        """The profile's servos that answer no ping, even patiently.

        Raises
        ------
        DynamixelError
            No servo answers at all: the bus is silent (wrong protocol or baud rate, no
            power, no cable). Found with one servo's patient waits rather than every
            servo's (18 x 4.25 s on a Bioloid: past the engine's start timeout, which
            then blamed a hanging sink).
        """
        ids = list(self.profile.servo_ids)
        # at the tick's timeout first; the model numbers the pings return are kept for _wrong_servos
        self._pinged_models = {sid: self.bus.ping(sid) for sid in ids}
        quiet = [sid for sid in ids if self._pinged_models[sid] is None]
        if ids and len(quiet) == len(ids):
            if self._patient(lambda: self.bus.ping(ids[0])) is None:
                raise DynamixelError(
                    f"no servo of robot {self.profile.name!r} answers on {self.bus.port_name} (protocol "
                    f"{self.bus.protocol:g}, {self.bus.baudrate} baud): check the protocol and baud rate "
                    "(the profile's, or the sink's protocol=/baudrate= options), the servos' power and the cable",
                    kind="silent", servo_id=ids[0])
            quiet = quiet[1:]
        return [sid for sid in quiet if not self._patient(lambda s=sid: self.bus.ping(s))]

    def _wrong_servos(self) -> list[str]:
        """One line per profile servo that is not what the profile drives; empty when all are.

        Checked before anything is written: a servo of another model (its model number,
        which a ping returns) has another register map; a protocol-2 servo in velocity or
        extended-position mode turns or winds where a goal position should hold it; an
        AX-12A with both angle limits 0 is in wheel mode and spins. None of these was
        checked until 24 Dec. A servo that does not answer a read is left to the other checks.
        """
        table = self.bus.table
        problems = []
        pinged = getattr(self, "_pinged_models", {})
        for sid in self.profile.servo_ids:
            model = pinged.get(sid)
            if model is None:
                model = self._patient(lambda s=sid: self.bus.ping(s))
            if model is not None and model != table.model_number:
                problems.append(f"servo {sid} reports model number {model}, not the {table.model}'s "
                                f"{table.model_number} (the profile's servo_model)")
                continue
            if "operating_mode" in table.registers:
                mode = self._patient(lambda s=sid: self.bus.read_register(s, "operating_mode"))
                if mode is not None and mode != POSITION_CONTROL:
                    problems.append(f"servo {sid} is in operating mode {mode} "
                                    f"({OPERATING_MODES.get(mode, 'unknown')}), not position control "
                                    f"({POSITION_CONTROL}): a goal position would not hold it")
            elif "cw_angle_limit" in table.registers:
                cw = self._patient(lambda s=sid: self.bus.read_register(s, "cw_angle_limit"))
                ccw = self._patient(lambda s=sid: self.bus.read_register(s, "ccw_angle_limit"))
                if cw == 0 and ccw == 0:
                    problems.append(f"servo {sid} is in wheel mode (CW and CCW angle limits both 0): "
                                    "it would spin, not hold a goal position")
        return problems

    def _patient(self, attempt):
        """``attempt()`` with each timeout of :attr:`open_waits_ms` until it returns non-None."""
        tick_latency = self.bus.latency_ms
        try:
            for wait_ms in self.open_waits_ms:
                self.bus.set_latency_ms(max(tick_latency, wait_ms))
                result = attempt()
                if result is not None:
                    return result
            return None
        finally:
            self.bus.set_latency_ms(tick_latency)

    def _read_every_servo(self, progress=None) -> list[int]:
        """Read each profile servo's status (patiently); returns the IDs that never answered."""
        read, unread = [], []
        for sid in self.profile.servo_ids:
            if progress is not None:
                progress()
            st = self._patient(lambda s=sid: self._answered_read(s))
            if st is None:
                unread.append(sid)
                st = self.bus.statuses[sid]
            read.append(st)
        self._publish(read, None)
        return unread

    def _answered_read(self, servo_id: int) -> ServoStatus | None:
        st = self.bus.read_status(servo_id)
        return st if st.answered else None

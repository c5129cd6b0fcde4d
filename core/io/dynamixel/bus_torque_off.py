"""Torque off of :class:`~core.io.dynamixel.bus.ServoBus` (a mixin, split off by idea).

Two paths: :meth:`TorqueOff.emergency_torque_off`, a raw broadcast safe from
any thread, also past a stuck owner (:mod:`core.io.dynamixel.raw_stop`), and
:meth:`TorqueOff.torque_off_all`, the owner's broadcast, then each servo read
back and told directly where torque is still on. Separate from
:mod:`core.io.dynamixel.bus` because it is the stop, the one part of the bus
that must work when everything else has failed.
"""

from __future__ import annotations

import contextlib
import os
import time

import dynamixel_sdk

from core.io.dynamixel import raw_stop
from core.io.dynamixel.status import DynamixelError

BROADCAST_ID = dynamixel_sdk.BROADCAST_ID
COMM_SUCCESS = dynamixel_sdk.COMM_SUCCESS


class TorqueOff:
    """Torque-off methods of ServoBus; relies on its ``_owned``, ``_sdk``, ``_port``, ``table``, ``ids``..."""

    # --- emergency stop ---------------------------------------------------------
    def emergency_torque_off(self, repeats: int = 3) -> None:
        """Torque-off broadcast from ANY thread, also while the owner thread is stuck.

        Written with one ``write()`` per packet on the open port's file
        descriptor (or on a descriptor of its own when the port is closed), so
        it neither needs the owner nor interleaves with the owner's packets
        (:mod:`core.io.dynamixel.raw_stop`). Sent ``repeats`` times 1 ms apart:
        on a half-duplex bus a status reply still on the wire would garble a
        single broadcast.

        Raises
        ------
        OSError
            The port cannot be written at all.
        """
        packet = raw_stop.torque_off_packet(int(self.protocol), self.table.reg("torque_enable").address)
        fd = None
        port = self._port
        with contextlib.suppress(Exception):
            if port is not None and port.is_open and not self.port_lost:
                fd = port.ser.fileno()
        try:
            if fd is None:
                raise OSError("port not open here")
            self._send_repeated(fd, packet, repeats)
        except OSError:
            # Closed by its owner meanwhile, or never open: a descriptor of our own.
            own = raw_stop.open_port(self.port_name, self.baudrate)
            try:
                self._send_repeated(own, packet, repeats)
            finally:
                os.close(own)
        self.torque_commanded = False

    @staticmethod
    def _send_repeated(fd: int, packet: bytes, repeats: int) -> None:
        for i in range(max(1, repeats)):
            if i:
                time.sleep(0.001)
            raw_stop.write_packet(fd, packet)

    def torque_off_all(self, verify: bool = True, retries: int = 1) -> dict[int, str]:
        """Torque off every servo NOW: one broadcast write (8 bytes on protocol 1.0).

        Then, if ``verify``, read each profile servo's torque enable and write
        0 to it directly where it is still on.

        Returns
        -------
        dict
            Servo ID -> ``"off"`` (read back 0), ``"forced_off"`` (read back
            1 after the broadcast; a direct write fixed it), ``"still_on"``,
            ``"no_answer"``; empty when not verified.

        Raises
        ------
        DynamixelError
            The broadcast could not be sent (port lost).
        """
        reg = self.table.reg("torque_enable")
        with self._owned():
            result = self._sdk("torque off broadcast", self._ph.write1ByteTxOnly, self._port,
                               BROADCAST_ID, reg.address, 0)
        if result != COMM_SUCCESS:
            raise self._comm_error("torque off broadcast", result, None)
        self.torque_commanded = False
        report: dict[int, str] = {}
        if not verify:
            return report
        for sid in self.ids:
            state = self.read_register(sid, "torque_enable")
            was_on = state == 1
            for _ in range(retries + 1):
                if state == 0:
                    break
                # Still on (it missed the broadcast) or no answer: tell it directly.
                with contextlib.suppress(DynamixelError):
                    self.write_register(sid, "torque_enable", 0)
                state = self.read_register(sid, "torque_enable")
                was_on = was_on or state == 1
            if state == 0:
                outcome = "forced_off" if was_on else "off"
            else:
                outcome = "no_answer" if state is None else "still_on"
            report[sid] = outcome
            st = self.statuses[sid]
            st.torque_on = None if state is None else bool(state)
        return report

"""``estop --port PORT`` with no ``--robot`` stops a robot whatever its protocol and speed.

Until 24 Dec no ``--robot`` meant the Bioloid's protocol 1 at 1 Mbps: the README's form of the
command left a protocol-2 robot (XM430 servos) under torque while its motion played on.
"""

from __future__ import annotations

import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest

from core.io.dynamixel import raw_stop
from core.io.dynamixel.emulator import ServoEmulator

pytestmark = pytest.mark.timeout(60)
REPO = Path(__file__).resolve().parent.parent
P2_OFF = raw_stop.torque_off_packet(2)


def run_estop(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", "estop", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=40)


def _port_speed(path: str) -> int:
    fd = raw_stop.os.open(path, raw_stop.os.O_RDWR | raw_stop.os.O_NOCTTY | raw_stop.os.O_NONBLOCK)
    try:
        return termios.tcgetattr(fd)[4]
    finally:
        raw_stop.os.close(fd)


def _set_port_speed(path: str, speed: int) -> int:
    """Set the port's speed as a program driving it would; returns the fd (kept open, as that program does)."""
    fd = raw_stop.os.open(path, raw_stop.os.O_RDWR | raw_stop.os.O_NOCTTY | raw_stop.os.O_NONBLOCK)
    attrs = termios.tcgetattr(fd)
    attrs[4] = attrs[5] = getattr(termios, f"B{speed}")
    termios.tcsetattr(fd, termios.TCSANOW, attrs)
    return fd


def test_a_protocol_2_robot_is_stopped_without_naming_it_and_the_port_is_left_as_it_was():
    with ServoEmulator(2, ids=[11, 12, 13, 21, 22, 23], return_delay_us=0) as emu:
        for sid in emu.torque_states():
            emu.set_register(sid, "torque_enable", 1)
        fd = _set_port_speed(emu.device_path, 115200)        # another program drives the robot at 115200
        try:
            since = time.monotonic()
            proc = run_estop("--port", emu.device_path, "--verify-s", "0.2")
            assert "Traceback" not in proc.stderr, proc.stderr
            assert not any(emu.torque_states().values()), proc.stdout      # the robot's torque is off
            got = emu.packets(since=since)
            assert got and got[0].raw == P2_OFF
            out = proc.stdout
            assert "protocols 1 and 2 (no --robot) at 1000000 and 57600 baud" in out
            assert "first at 115200 baud, the port's current speed" in out
            assert proc.returncode == 1 and "NOT VERIFIED" in out          # its servos were not read back ...
            assert "name it: --robot NAME|PATH" in out                     # ... and it says how to
            assert _port_speed(emu.device_path) == termios.B115200         # the driving program's speed
        finally:
            raw_stop.os.close(fd)


def test_send_at_speeds_writes_at_the_current_speed_first_then_each(tmp_path):
    with ServoEmulator(1, ids=[1, 2], return_delay_us=0) as emu:
        fd = _set_port_speed(emu.device_path, 230400)
        try:
            _, speeds = raw_stop.send_at_speeds(emu.device_path, [1_000_000, 57_600],
                                                [raw_stop.torque_off_packet(1)])
            assert speeds == [230400, 1_000_000, 57_600]
            _, speeds = raw_stop.send_at_speeds(emu.device_path, [1_000_000], [raw_stop.torque_off_packet(1)],
                                                current_first=False)
            assert speeds == [1_000_000]
            assert _port_speed(emu.device_path) == termios.B230400
        finally:
            raw_stop.os.close(fd)
        with pytest.raises(OSError, match="no termios speed"):
            raw_stop.send_at_speeds(emu.device_path, [1234], [raw_stop.torque_off_packet(1)])


def test_a_named_robot_broadcasts_at_its_own_speed_only():
    with ServoEmulator(1, ids=range(1, 19), return_delay_us=0) as emu:
        proc = run_estop("--port", emu.device_path, "--robot", "bioloid")
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "with protocol 1 at 1000000 baud (AX-12A)" in proc.stdout and "current speed" not in proc.stdout

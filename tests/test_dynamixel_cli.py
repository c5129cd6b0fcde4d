"""The estop and servo-emulator commands, as real subprocesses."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from core.errors import ServoBusError, UPGError
from core.io.dynamixel.bus import ServoBus
from core.io.dynamixel.emulator import ServoEmulator
from core.io.dynamixel.sink import DynamixelSink
from core.robot import load_profile

pytestmark = pytest.mark.timeout(60)
REPO = Path(__file__).resolve().parent.parent


def run_core(*args: str, timeout: float = 40.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def test_estop_turns_every_servo_off():
    with ServoEmulator(1, ids=range(1, 19), return_delay_us=0, realtime=True) as emu:
        for sid in range(1, 19):
            emu.set_register(sid, "torque_enable", 1)
        since = time.monotonic()
        proc = run_core("estop", "--port", emu.device_path)
        assert proc.returncode == 0, proc.stderr
        assert "torque off broadcast sent" in proc.stdout
        assert "torque off (read back): servo 1, 2, 3" in proc.stdout
        assert "verified: 18 of 18 servos read back torque off" in proc.stdout
        off = emu.packets(since=since)
        assert off[0].raw == bytes.fromhex("ff ff fe 04 03 18 00 e2")
        assert not any(emu.torque_states().values())


def test_estop_never_claims_what_it_did_not_read_back():
    with ServoEmulator(1, ids=range(1, 19), return_delay_us=0, realtime=True) as emu:
        emu.make_silent(18)                      # its torque cannot be read back
        proc = run_core("estop", "--port", emu.device_path, "--verify-s", "0.3")
        assert proc.returncode == 1, proc.stdout + proc.stderr
        assert "NO ANSWER: not verified: servo 18" in proc.stdout
        assert "NOT VERIFIED: 17 of 18 servos read back torque off" in proc.stdout
        proc = run_core("estop", "--port", emu.device_path, "--no-verify")
        assert proc.returncode == 0 and "NOT VERIFIED (--no-verify)" in proc.stdout


def test_estop_sends_its_broadcast_before_loading_numpy_or_the_sdk():
    # -X importtime lists every import on stderr, in order; the broadcast line is on stdout.
    # With --no-verify nothing heavy is needed at all.
    with ServoEmulator(1, ids=range(1, 19), return_delay_us=0) as emu:
        proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "core", "estop", "--port",
                               emu.device_path, "--no-verify"], cwd=REPO, capture_output=True, text=True,
                              timeout=40)
        assert proc.returncode == 0, proc.stderr[-2000:]
        imported = {line.split("|")[-1].strip() for line in proc.stderr.splitlines() if "|" in line}
        assert "core.io.dynamixel.raw_stop" in imported
        assert not {"numpy", "dynamixel_sdk", "serial", "core.robot"} & imported
        assert emu.packets()[0].raw == bytes.fromhex("ff ff fe 04 03 18 00 e2")


def test_estop_while_another_process_plays_and_its_goals_would_switch_torque_back_on():
    profile = load_profile("bioloid")
    with ServoEmulator(1, ids=range(1, 19), return_delay_us=0, realtime=True) as emu:
        emu.set_goal_enables_torque(True)        # AX-12A firmware: a goal position means torque on
        sink = DynamixelSink(emu.device_path, profile, latency_ms=25.0, silent_after=10**6,
                             open_waits_ms=(250.0, 1000.0, 3000.0))
        sink.open()
        stop = threading.Event()
        stopped_by: list[Exception] = []

        def play():
            k = 0
            while not stop.is_set():
                try:
                    sink.write(profile.rest_deg, k * 0.01)   # our reads may get the estop's replies: fine
                except ServoBusError as exc:
                    stopped_by.append(exc)                    # what the engine latches on
                    return
                k += 1
                time.sleep(0.01)

        player = threading.Thread(target=play)
        player.start()
        try:
            time.sleep(0.3)
            assert all(emu.torque_states().values())
            since = time.monotonic()
            proc = run_core("estop", "--port", emu.device_path)
            assert proc.returncode == 0, proc.stderr + proc.stdout
            assert emu.packets(since=since, instruction=0x03)[0].raw == bytes.fromhex("ff ff fe 04 03 18 00 e2")
            player.join(10)
            assert stopped_by and stopped_by[0].kind == "torque_lost"
            assert "torque OFF" in str(stopped_by[0])
            assert not any(emu.torque_states().values())
        finally:
            stop.set()
            player.join()
            sink.close()


def test_estop_without_port_fails():
    proc = run_core("estop", "--port", "/dev/no-such-servo-port")
    assert proc.returncode == 2
    assert "cannot open servo port /dev/no-such-servo-port" in proc.stderr


def test_servo_emulator_command_serves_until_sigterm():
    proc = subprocess.Popen([sys.executable, "-m", "core", "servo-emulator", "--protocol", "2",
                             "--ids", "1-6", "--fault", "3:overheat", "--fault", "6:silent"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/") and os.path.exists(path)
        bus = ServoBus(path, load_profile("xm430_arm"), latency_ms=25.0)
        bus.open()
        assert bus.scan() == {1: 1020, 2: 1020, 3: 1020, 4: 1020, 5: 1020}
        assert "overheat" in bus.sync_read_status([3])[3].alarms
        bus.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "stopped after" in err


def test_servo_emulator_rejects_bad_arguments():
    proc = run_core("servo-emulator", "--fault", "3:melted")
    assert proc.returncode == 2 and "bad fault" in proc.stderr
    from core.cli import build_parser

    args = build_parser().parse_args(["servo-emulator", "--ids", "1-2", "--fault", "9:silent"])
    with pytest.raises(UPGError, match="names no emulated servo"):
        args.func(args)


def test_the_estop_broadcast_written_by_hand_is_the_protocols_packet():
    """raw_stop frames its one packet itself (no imports before the broadcast): check it."""
    from core.io.dynamixel import emulator_protocol as proto
    from core.io.dynamixel import raw_stop
    from core.io.dynamixel.control_tables import CONTROL_TABLES

    for table in CONTROL_TABLES.values():
        assert raw_stop.TORQUE_ENABLE_ADDRESS[int(table.protocol)] == table.reg("torque_enable").address
    assert raw_stop.torque_off_packet(1) == proto.p1_packet(0xFE, proto.WRITE, bytes([24, 0]))
    assert raw_stop.torque_off_packet(2) == proto.p2_packet(0xFE, proto.WRITE, bytes([64, 0, 0]))
    assert raw_stop.torque_off_packet(2) == bytes.fromhex("ff ff fd 00 fe 06 00 03 40 00 00") + bytes(
        [proto.crc16(bytes.fromhex("ff ff fd 00 fe 06 00 03 40 00 00")) & 0xFF,
         proto.crc16(bytes.fromhex("ff ff fd 00 fe 06 00 03 40 00 00")) >> 8])

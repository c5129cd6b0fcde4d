"""``python -m core estop`` with bad input: the broadcast goes out whenever it can, errors are one line."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from core.io.dynamixel import raw_stop
from core.io.dynamixel.emulator import ServoEmulator

pytestmark = pytest.mark.timeout(60)
REPO = Path(__file__).resolve().parent.parent
P1_OFF = bytes.fromhex("ff ff fe 04 03 18 00 e2")
P2_OFF = raw_stop.torque_off_packet(2)
READ = 0x02


def run_estop(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", "estop", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=40)


def torque_on(emu: ServoEmulator) -> None:
    for sid in emu.torque_states():
        emu.set_register(sid, "torque_enable", 1)


def assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert "Traceback" not in proc.stderr, proc.stderr
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


def assert_broadcast_then_nothing_read(emu: ServoEmulator, since: float, proc: subprocess.CompletedProcess,
                                       first: bytes) -> None:
    """The broadcast went out first and turned every servo off; nothing was read back; exit 2."""
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout.startswith("torque off broadcast sent on"), proc.stdout
    assert "verified:" not in proc.stdout
    got = emu.packets(since=since)
    assert got and got[0].raw == first
    assert not emu.packets(since=since, instruction=READ)
    assert not any(emu.torque_states().values())


# --- 1: the profile cannot stop the broadcast ---------------------------------------------------

def test_unreadable_profile_still_broadcasts_first_with_the_flags_and_the_default_baud_rate():
    with ServoEmulator(1, ids=range(1, 7), return_delay_us=0) as emu:
        torque_on(emu)
        since = time.monotonic()
        proc = run_estop("--port", emu.device_path, "--robot", "nosuch", "--protocol", "1")
        assert_broadcast_then_nothing_read(emu, since, proc, P1_OFF)
        assert "with protocol 1 at 1000000 baud (the Bioloid default)" in proc.stdout
        assert_one_line_error(proc, "cannot read robot profile")


@pytest.mark.parametrize("emu_protocol", [1, 2])
def test_a_profile_protocol_that_is_no_protocol_broadcasts_on_both(tmp_path, emu_protocol):
    profile = tmp_path / "bad.toml"
    profile.write_text('[robot]\nprotocol = "abc"\nbaudrate = 1000000\n', encoding="utf-8")
    with ServoEmulator(emu_protocol, ids=range(1, 5), return_delay_us=0) as emu:
        torque_on(emu)
        since = time.monotonic()
        proc = run_estop("--port", emu.device_path, "--robot", str(profile))
        # The emulator keeps only its own protocol's packets: the other one was discarded, harmlessly.
        assert_broadcast_then_nothing_read(emu, since, proc, P1_OFF if emu_protocol == 1 else P2_OFF)
        assert "with protocols 1 and 2 (protocol unknown) at 1000000 baud" in proc.stdout
        assert_one_line_error(proc, "field 'protocol' must be 1.0 or 2.0, got 'abc'")


def test_a_profile_baud_rate_that_is_no_number_broadcasts_at_the_default(tmp_path):
    profile = tmp_path / "bad.toml"
    profile.write_text('[robot]\nprotocol = 1.0\nbaudrate = "x"\n', encoding="utf-8")
    with ServoEmulator(1, ids=range(1, 5), return_delay_us=0) as emu:
        torque_on(emu)
        since = time.monotonic()
        proc = run_estop("--port", emu.device_path, "--robot", str(profile))
        assert_broadcast_then_nothing_read(emu, since, proc, P1_OFF)
        assert "with protocol 1 at 1000000 baud (the Bioloid default)" in proc.stdout
        assert_one_line_error(proc, "field 'baudrate' must be a serial port speed, got 'x'")


# --- 2: a port that is no serial port ----------------------------------------------------------

@pytest.mark.parametrize("kind", ["dev_null", "regular_file"])
def test_a_port_that_is_not_a_tty_is_one_line_and_exit_2(tmp_path, kind):
    port = "/dev/null" if kind == "dev_null" else str(tmp_path / "not-a-port")
    if kind == "regular_file":
        Path(port).write_bytes(b"")
    proc = run_estop("--port", port, "--no-verify")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert_one_line_error(proc, f"cannot open servo port {port}: ")
    assert len(proc.stderr.strip().splitlines()) == 1
    if kind == "regular_file":
        assert Path(port).read_bytes() == b""          # never written to


def test_open_port_raises_oserror_for_a_non_tty_and_a_non_speed(tmp_path):
    path = tmp_path / "file"
    path.write_bytes(b"")
    with pytest.raises(OSError, match="Inappropriate ioctl"):
        raw_stop.open_port(str(path), 1_000_000)
    with pytest.raises(OSError, match="baud rate 0"):       # B0 would hang the line up
        raw_stop.open_port(str(path), 0)


# --- 3: nonsense option values ---------------------------------------------------------------

@pytest.mark.parametrize("flag,value", [("--verify-s", "-1"), ("--verify-s", "nan"), ("--verify-s", "abc"),
                                        ("--timeout-ms", "-5"), ("--timeout-ms", "inf")])
def test_nonsense_read_back_options_are_refused_after_the_broadcast(flag, value):
    with ServoEmulator(1, ids=range(1, 19), return_delay_us=0) as emu:
        torque_on(emu)
        since = time.monotonic()
        proc = run_estop("--port", emu.device_path, flag, value)
        assert_broadcast_then_nothing_read(emu, since, proc, P1_OFF)
        assert_one_line_error(proc, f"error: {flag} must be a number >= 0, got {value!r}")


@pytest.mark.parametrize("value", ["0", "-9600", "x", "1234"])
def test_a_baud_rate_the_port_cannot_take_sends_nothing(value):
    with ServoEmulator(1, ids=range(1, 5), return_delay_us=0) as emu:
        proc = run_estop("--port", emu.device_path, "--baudrate", value)
        assert proc.returncode == 2, proc.stdout + proc.stderr
        assert "broadcast sent" not in proc.stdout
        assert_one_line_error(proc, f"--baudrate must be a serial port speed such as 1000000, got {value!r}")
        assert emu.wait_for_packet(lambda p: True, timeout=0.3) is None


def test_a_protocol_flag_that_is_no_protocol_broadcasts_on_both():
    with ServoEmulator(2, ids=range(1, 5), return_delay_us=0) as emu:
        torque_on(emu)
        since = time.monotonic()
        proc = run_estop("--port", emu.device_path, "--protocol", "3")
        assert_broadcast_then_nothing_read(emu, since, proc, P2_OFF)
        assert_one_line_error(proc, "--protocol must be 1 or 2, got '3'")


def test_a_mistyped_option_is_reported_after_the_broadcast():
    with ServoEmulator(1, ids=range(1, 5), return_delay_us=0) as emu:
        torque_on(emu)
        since = time.monotonic()
        proc = run_estop("--port", emu.device_path, "--verfy-s", "1")
        assert_broadcast_then_nothing_read(emu, since, proc, P1_OFF)
        assert_one_line_error(proc, "unrecognized arguments: --verfy-s 1")


# --- 4: --no-verify's exit code, as documented --------------------------------------------------

def test_no_verify_exit_code_is_what_the_doc_and_help_say():
    with ServoEmulator(1, ids=range(1, 5), return_delay_us=0) as emu:
        proc = run_estop("--port", emu.device_path, "--no-verify")
        assert proc.returncode == 0 and "NOT VERIFIED (--no-verify)" in proc.stdout
    helptext = " ".join(run_estop("--help").stdout.split())
    assert "exit 0 then means the broadcast was written to the port, not that a servo read back off" in helptext
    doc = " ".join((REPO / "docs" / "servos.md").read_text(encoding="utf-8").split())
    assert "0 only when every servo read back off" not in doc          # the old claim --no-verify broke
    exit_codes = re.search(r"Exit code: (.*?); 1 when", doc).group(1)
    assert "with `--no-verify`" in exit_codes and "when the broadcast was written" in exit_codes
    docstring = " ".join(open(os.path.join(REPO, "core", "cli", "estop.py"), encoding="utf-8").read().split())
    assert "Exit 0 only when every servo read back off" not in docstring

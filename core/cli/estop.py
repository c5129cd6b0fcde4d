"""``python -m core estop``: torque off on every servo of a port, from any shell, fast, verified.

Order matters here: the broadcast goes out first, written straight to the port
with the standard library (:mod:`core.io.dynamixel.raw_stop`), before numpy
and ``dynamixel_sdk`` are imported (they cost most of a second); the command
dispatcher (:func:`core.cli.main`) starts this command without importing the
others. Only then is every servo read back through the SDK.

Nothing that can still be sent waits for a check: the bus settings come from
``--protocol``/``--baudrate``, else the robot profile (``--robot``); with no
robot named the bus is not known, and the broadcast goes out on protocols 1
and 2 at the port's current speed (a program driving the robot set it), then
at 1,000,000 and 57,600 baud, and the port's settings are restored; a servo
ignores the other protocol's packet and a packet at another speed. Where the
profile's protocol is unusable, the broadcast goes out on both protocols. A profile or read-back option that is unusable is reported
only after the broadcast, with exit 2 and no read-back. The one problem that
stops the command before anything is sent is a ``--baudrate`` the port cannot
be set to (0, negative, not a number): no packet can be sent at that speed,
and a guessed speed is not what was asked for.

The read-back is honest: a servo counts as off only when it *read back* 0, in
two passes at least :data:`SETTLE_S` apart (a program still playing on the
port may send one more goal, which some firmware takes as "torque on", before
its own torque check latches its stop). A servo still on is told directly and
the broadcast repeated, until ``--verify-s``. Exit 0 when every servo read
back off, or with ``--no-verify`` when the broadcast was written (nothing was
read back); 1 when one is still on or never answered (not verified); 2 when
the port cannot be opened, or an option or the profile is unusable.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from core.cli._estop_settings import (DEFAULT_BAUDRATE, UNKNOWN_BAUDRATES, bus_settings,
                                      check_readback_options, parse_baudrate)

#: Time between the two read-back passes that must both find every servo off (s).
SETTLE_S = 0.05



def add_args(p: argparse.ArgumentParser) -> None:
    """Add estop's options to ``p`` (numbers as text: :func:`run` checks them)."""
    # Numbers are taken as text and checked by run(): argparse's own refusal would exit before the broadcast.
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0 or an emulator pty")
    p.add_argument("--protocol", default=None, metavar="{1,2}",
                   help="Dynamixel protocol (default: the robot profile's; when neither is usable, "
                        "the broadcast goes out on both)")
    p.add_argument("--robot", default=None,
                   help="robot profile name or TOML path: its protocol, speed and servo IDs (default: not "
                        "known: the broadcast goes out on protocols 1 and 2 at the port's current speed, "
                        "1000000 and 57600 baud, and the Bioloid's servos are read back)")
    p.add_argument("--baudrate", default=None,
                   help=f"default: the profile's, else {DEFAULT_BAUDRATE}; a speed the port cannot be "
                        "set to stops the command before anything is sent")
    p.add_argument("--timeout-ms", default="20",
                   help="slack on each read-back's timeout, >= 0 (default 20 ms: enough for an FTDI "
                        "adapter with its default 16 ms latency timer)")
    p.add_argument("--verify-s", default="2",
                   help="keep reading back and forcing off for up to this long, >= 0 (default 2 s)")
    p.add_argument("--no-verify", action="store_true",
                   help="only send the broadcast (reported as not verified); exit 0 then means "
                        "the broadcast was written to the port, not that a servo read back off")


DESCRIPTION = ("Broadcast torque off on the servo port (one packet, every servo, sent before anything else "
               "is loaded), then read back each profile servo's torque, force it off where it is still on, "
               "and report what was read back. Works while another process plays on the same port (Linux "
               "lets two processes open it); that process's engine notices the torque went off and latches "
               "its own emergency stop. Exit 0: every servo read back off (with --no-verify: the broadcast "
               "was written); 1: not verified; 2: the port cannot be opened, or an option or the profile is "
               "unusable (the broadcast is still sent where it can be).")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("estop", help="emergency stop: torque off on every servo of a port",
                              description=DESCRIPTION)
    add_args(p)
    p.set_defaults(func=run)


def main(argv: list[str]) -> int:
    """The fast entry: parse and run with nothing else of the command line loaded.

    Parameters
    ----------
    argv : list of str
        The arguments after ``estop``.

    Returns
    -------
    int
        The exit code (see the module docstring).
    """
    p = argparse.ArgumentParser(prog="python -m core estop", description=DESCRIPTION)
    add_args(p)
    # A mistyped option must not cost the broadcast: it is reported after it (run()).
    args, unrecognized = p.parse_known_args(argv)
    args.unrecognized = unrecognized
    return run(args)


def run(args: argparse.Namespace) -> int:
    """Broadcast torque off first, then report what is wrong or read every servo back.

    Parameters
    ----------
    args : argparse.Namespace
        As :func:`add_args` defines them (``unrecognized``: arguments
        :func:`main` did not know, reported after the broadcast).

    Returns
    -------
    int
        0 verified (or, with ``--no-verify``, the broadcast written), 1 not
        verified, 2 an option or the profile unusable (after the broadcast).

    Raises
    ------
    ServoBusError
        The port cannot be opened (exit 2), or the read-back's SDK failed.
    """
    baud_flag = parse_baudrate(args.baudrate) if args.baudrate is not None else None
    if args.baudrate is not None and baud_flag is None:
        # The only refusal before the broadcast: nothing can be sent at that speed.
        print(f"error: --baudrate must be a serial port speed such as {DEFAULT_BAUDRATE}, got {args.baudrate!r}; "
              "nothing was sent", file=sys.stderr)
        return 2
    protocols, bauds, words, problems = bus_settings(args.robot, args.protocol, baud_flag)
    problems += check_readback_options(args)
    sent, speeds = _broadcast(args.port, bauds, protocols, problems, current_first=args.robot is None)
    since = _since_process_start_ms(sent)
    extra = [s for s in speeds if s not in bauds]
    if extra:
        words += f" (first at {extra[0]} baud, the port's current speed)"
    print(f"torque off broadcast sent on {args.port} with {words}"
          + (f", {since:.0f} ms after the command started" if since is not None else ""), flush=True)
    if problems:
        print("  NOT VERIFIED: no servo was read back (see the errors)", flush=True)
        for problem in problems:
            print(f"error: {problem}", file=sys.stderr)
        return 2
    if args.no_verify:
        print("  NOT VERIFIED (--no-verify): no servo was read back")
        return 0
    if args.robot is None:
        # The Bioloid's servos are read back, at the speed the port was driven at if it was
        # (a program playing set it), and the port is left at that speed afterwards.
        from core.io.dynamixel.raw_stop import PreservedPortSettings

        speed = extra[0] if extra and extra[0] >= min(UNKNOWN_BAUDRATES) else bauds[0]
        with PreservedPortSettings(args.port):
            return verify(args, protocols[0], speed)
    return verify(args, protocols[0], bauds[0])


def _broadcast(port: str, bauds: tuple[int, ...], protocols: tuple[int, ...], problems: list[str],
               current_first: bool = False) -> tuple[float, list[int]]:
    """Write the torque-off broadcast for each protocol at each speed: (time the first went out, speeds)."""
    from core.errors import ServoBusError
    from core.io.dynamixel import raw_stop

    packets = [raw_stop.torque_off_packet(p) for p in protocols]
    try:
        if len(bauds) == 1 and not current_first:
            return raw_stop.send_packets(port, bauds[0], packets), [bauds[0]]
        return raw_stop.send_at_speeds(port, list(bauds), packets, current_first=current_first)
    except OSError as exc:
        for problem in problems:        # said too, so one run shows everything to fix
            print(f"error: {problem}", file=sys.stderr)
        raise ServoBusError(f"cannot open servo port {port}: {exc.strerror or exc}") from None


def verify(args: argparse.Namespace, protocol: int, baudrate: int) -> int:
    """Read back every servo until two passes ``SETTLE_S`` apart find all off, or ``--verify-s`` is up."""
    import contextlib

    from core.io.dynamixel.bus import ServoBus
    from core.io.dynamixel.status import DynamixelError
    from core.robot import load_profile

    profile = load_profile(args.robot or "bioloid")
    # any_model: the read-back only reads and clears Torque Enable, the same register on every
    # model of a protocol (a --protocol override, a model without a control table)
    bus = ServoBus(args.port, profile, protocol=protocol, baudrate=baudrate, latency_ms=args.timeout_ms,
                   any_model=True)
    bus.open()                      # DynamixelError (a ServoBusError) -> exit 2 with the reason
    seen_on: set[int] = set()
    last: dict[int, int | None] = {}
    clean_passes = 0
    deadline = time.monotonic() + max(0.0, args.verify_s)
    try:
        while True:
            for sid in profile.servo_ids:
                state = _read_torque(bus, sid)
                if state is None:                       # a reply may have gone to another program: once more
                    state = _read_torque(bus, sid)
                if state == 1:
                    seen_on.add(sid)
                    with contextlib.suppress(DynamixelError):
                        bus.write_register(sid, "torque_enable", 0)
                last[sid] = state
            if all(v == 0 for v in last.values()):
                clean_passes += 1
                if clean_passes >= 2:
                    break
            else:
                clean_passes = 0
                with contextlib.suppress(DynamixelError):
                    bus.torque_off_all(verify=False)
            if time.monotonic() >= deadline:
                break
            time.sleep(SETTLE_S)
    finally:
        bus.close()                 # broadcasts torque off once more on the way out: harmless
    code = _report(last, seen_on, clean_passes >= 2)
    if args.robot is None and last and all(v is None for v in last.values()):
        print(f"  no servo answered as the Bioloid's (protocol {protocol} at {baudrate} baud): the torque-off "
              "broadcast went out on both protocols at the speeds above, but to read your robot's servos "
              "back name it: --robot NAME|PATH")
    return code


def _read_torque(bus, sid: int) -> int | None:
    """One read-back of ``sid``'s torque; None when it did not come back.

    A program still playing on the same port reads from it too and may take this
    read's reply; pyserial reports that as a lost port ("readiness to read but
    returned no data"). During the read-back it is a missed reply, tried again
    until ``--verify-s`` is up (and reported as not verified if it never answers);
    a port that really went away fails every write as well and ends in the report.
    """
    from core.io.dynamixel.status import DynamixelError

    try:
        return bus.read_register(sid, "torque_enable")
    except DynamixelError as exc:
        if getattr(exc, "kind", None) == "port_lost":
            return None
        raise


def _report(last: dict[int, int | None], seen_on: set[int], confirmed: bool) -> int:
    groups: dict[str, list[int]] = {}
    for sid, state in last.items():
        if state == 0:
            outcome = "forced_off" if sid in seen_on else "off"
        else:
            outcome = "still_on" if state == 1 else "no_answer"
        groups.setdefault(outcome, []).append(sid)
    labels = {"off": "torque off (read back)", "forced_off": "was on again, forced off (read back)",
              "still_on": "STILL ON", "no_answer": "NO ANSWER: not verified"}
    for outcome in ("off", "forced_off", "still_on", "no_answer"):
        if outcome in groups:
            print(f"  {labels[outcome]}: servo {', '.join(map(str, groups[outcome]))}")
    ok = confirmed and not groups.get("still_on") and not groups.get("no_answer")
    n_off = len(groups.get("off", [])) + len(groups.get("forced_off", []))
    if ok:
        print(f"verified: {n_off} of {len(last)} servos read back torque off, twice {SETTLE_S * 1e3:.0f} ms apart")
        return 0
    print(f"NOT VERIFIED: {n_off} of {len(last)} servos read back torque off"
          + ("" if confirmed else "; the last read-back pass did not confirm them all"))
    return 1


def _since_process_start_ms(now_monotonic: float) -> float | None:
    """Milliseconds from this process's start to ``now_monotonic`` (Linux /proc; 10 ms resolution)."""
    try:
        with open("/proc/self/stat", "rb") as f:
            start_ticks = int(f.read().rsplit(b")", 1)[1].split()[19])   # field 22: start, clock ticks after boot
        hz = os.sysconf("SC_CLK_TCK")
        boot_now = time.clock_gettime(time.CLOCK_BOOTTIME)
    except (OSError, ValueError, IndexError, AttributeError):
        return None
    elapsed = boot_now - start_ticks / hz - (time.monotonic() - now_monotonic)
    return max(0.0, elapsed * 1e3)

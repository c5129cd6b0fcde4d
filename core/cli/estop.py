"""``python -m core estop``: torque off on every servo of a port, from any shell, fast, verified.

Order matters here: the broadcast goes out first, written straight to the port
with the standard library (:mod:`core.io.dynamixel.raw_stop`), before numpy
and ``dynamixel_sdk`` are imported (they cost most of a second); the command
dispatcher (:func:`core.cli.main`) starts this command without importing the
others. Only then is every servo read back through the SDK.

The read-back is honest: a servo counts as off only when it *read back* 0, in
two passes at least :data:`SETTLE_S` apart (a program still playing on the
port may send one more goal, which some firmware takes as "torque on", before
its own torque check latches its stop). A servo still on is told directly and
the broadcast repeated, until ``--verify-s``. Exit 0 only when every servo read
back off; 1 when one is still on or never answered (not verified); 2 when the
port cannot be opened.
"""

from __future__ import annotations

import argparse
import os
import time

#: Time between the two read-back passes that must both find every servo off (s).
SETTLE_S = 0.05


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0 or an emulator pty")
    p.add_argument("--protocol", type=int, choices=(1, 2), default=None,
                   help="Dynamixel protocol (default: the robot profile's)")
    p.add_argument("--robot", default="bioloid", help="robot profile name or TOML path (servo IDs to verify)")
    p.add_argument("--baudrate", type=int, default=None, help="default: the profile's")
    p.add_argument("--timeout-ms", type=float, default=20.0,
                   help="slack on each read-back's timeout (default 20 ms: enough for an FTDI "
                        "adapter with its default 16 ms latency timer)")
    p.add_argument("--verify-s", type=float, default=2.0,
                   help="keep reading back and forcing off for up to this long (default 2 s)")
    p.add_argument("--no-verify", action="store_true", help="only send the broadcast (reported as not verified)")


DESCRIPTION = ("Broadcast torque off on the servo port (one packet, every servo, sent before anything else "
               "is loaded), then read back each profile servo's torque, force it off where it is still on, "
               "and report what was read back. Works while another process plays on the same port (Linux "
               "lets two processes open it); that process's engine notices the torque went off and latches "
               "its own emergency stop.")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("estop", help="emergency stop: torque off on every servo of a port",
                              description=DESCRIPTION)
    add_args(p)
    p.set_defaults(func=run)


def main(argv: list[str]) -> int:
    """The fast entry: parse and run with nothing else of the command line loaded."""
    p = argparse.ArgumentParser(prog="python -m core estop", description=DESCRIPTION)
    add_args(p)
    return run(p.parse_args(argv))


def bus_settings(robot: str, protocol: int | None, baudrate: int | None) -> tuple[int, int, str, int, tuple[int, ...]]:
    """(protocol, baud rate, servo model, torque-enable address, servo IDs) from the profile, without numpy.

    Reads the profile TOML the way :func:`core.robot.load_profile` finds it;
    the full validation runs later, with the read-back.
    """
    import tomllib
    from pathlib import Path

    from core.errors import ProfileError
    from core.io.dynamixel.raw_stop import TORQUE_ENABLE_ADDRESS

    path = Path(robot)
    if not path.suffix and not path.exists():
        path = Path(__file__).resolve().parents[2] / "resources" / "robots" / f"{robot}.toml"
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ProfileError(f"{path}: cannot read robot profile ({exc})") from None
    head = data.get("robot", {})
    proto = int(float(protocol if protocol is not None else head.get("protocol", 1)))
    baud = int(baudrate if baudrate is not None else head.get("baudrate", 1_000_000))
    if proto not in TORQUE_ENABLE_ADDRESS:
        raise ProfileError(f"{path}: protocol must be 1 or 2, got {proto}")
    # The servo model's control table is checked with the read-back; the broadcast needs only
    # the protocol's Torque Enable address (the same for every model we drive, see raw_stop).
    model = str(head.get("servo_model", "")) if protocol is None else f"protocol {proto} servos"
    ids = tuple(int(j["servo_id"]) for j in data.get("joints", []) if "servo_id" in j)
    return proto, baud, model, TORQUE_ENABLE_ADDRESS[proto], ids


def run(args: argparse.Namespace) -> int:
    from core.errors import ServoBusError
    from core.io.dynamixel import raw_stop

    proto, baud, model, address, _ids = bus_settings(args.robot, args.protocol, args.baudrate)
    try:
        sent = raw_stop.broadcast_torque_off(args.port, baud, proto, address)
    except OSError as exc:
        raise ServoBusError(f"cannot open servo port {args.port}: {exc.strerror or exc}") from None
    since = _since_process_start_ms(sent)
    print(f"torque off broadcast sent on {args.port} (protocol {proto}, {model or 'servos'})"
          + (f", {since:.0f} ms after the command started" if since is not None else ""), flush=True)
    if args.no_verify:
        print("  NOT VERIFIED (--no-verify): no servo was read back")
        return 0
    return verify(args, proto, baud)


def verify(args: argparse.Namespace, protocol: int, baudrate: int) -> int:
    """Read back every servo until two passes ``SETTLE_S`` apart find all off, or ``--verify-s`` is up."""
    import contextlib

    from core.io.dynamixel.bus import ServoBus
    from core.io.dynamixel.status import DynamixelError
    from core.robot import load_profile

    profile = load_profile(args.robot)
    bus = ServoBus(args.port, profile, protocol=protocol, baudrate=baudrate, latency_ms=args.timeout_ms)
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
    return _report(last, seen_on, clean_passes >= 2)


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

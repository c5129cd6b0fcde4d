"""``python -m core servo-emulator``: emulated Dynamixel servos on a pseudo-terminal."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from core.errors import UPGError

FAULT_KINDS = ("silent", "checksum", "overheat", "overload", "voltage")


def parse_ids(text: str) -> list[int]:
    """``"1-18"`` / ``"1,3,5-7"`` -> list of servo IDs."""
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                ids.extend(range(lo, hi + 1))
            else:
                ids.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad servo id list {text!r} (use e.g. 1-18 or 1,2,5-8)") from None
    if not ids or any(not 0 <= i <= 252 for i in ids):
        raise argparse.ArgumentTypeError(f"servo ids must be in 0..252, got {text!r}")
    return ids


def parse_fault(text: str) -> tuple[int, str]:
    """``"3:overheat"`` -> (3, "overheat")."""
    sid, _, kind = text.partition(":")
    if not sid.isdigit() or kind not in FAULT_KINDS:
        raise argparse.ArgumentTypeError(f"bad fault {text!r}: use ID:KIND with KIND one of {', '.join(FAULT_KINDS)}")
    return int(sid), kind


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "servo-emulator", help="emulated Dynamixel servos on a pseudo-terminal",
        description="Open a pseudo-terminal, print its device path (one line), and answer on it as "
                    "Dynamixel servos do, until Ctrl-C or SIGTERM. Use the path as the servo port.")
    p.add_argument("--protocol", type=int, choices=(1, 2), default=1,
                   help="1: AX-12A servos (default); 2: XM430-W350 servos")
    p.add_argument("--ids", type=parse_ids, default=list(range(1, 19)), help="servo IDs, e.g. 1-18 (default)")
    p.add_argument("--model", default=None, help="servo model (default: AX-12A for 1, XM430-W350 for 2)")
    p.add_argument("--return-delay-us", type=float, default=None,
                   help="return delay of every servo in microseconds (default: factory 500)")
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                   help="serve from a SCHED_FIFO thread where the system allows it, as real servos are never "
                        "late (default on)")
    p.add_argument("--fault", type=parse_fault, action="append", default=[], metavar="ID:KIND",
                   help=f"inject a fault at start; KIND: {', '.join(FAULT_KINDS)} (repeatable)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from core.io.dynamixel.emulator import ServoEmulator

    try:
        emu = ServoEmulator(protocol=args.protocol, ids=args.ids, model=args.model,
                            return_delay_us=args.return_delay_us, realtime=args.realtime)
    except (ValueError, KeyError) as exc:
        raise UPGError(f"servo-emulator: {exc}") from None
    for sid, kind in args.fault:
        if sid not in emu.servos:
            emu.stop()
            raise UPGError(f"servo-emulator: --fault {sid}:{kind} names no emulated servo")
        if kind == "silent":
            emu.make_silent(sid)
        elif kind == "checksum":
            emu.corrupt_checksum(sid)
        else:
            emu.set_alarm(sid, kind)
    stop = threading.Event()

    def _on_signal(signum, frame):
        stop.set()

    old_term = signal.signal(signal.SIGTERM, _on_signal)
    emu.start()                     # returns once it serves: the path printed is ready to use
    print(emu.device_path, flush=True)
    print(f"servo-emulator: protocol {args.protocol}, {emu.table.model} x {len(emu.servos)} "
          f"(ids {min(emu.servos)}..{max(emu.servos)}); Ctrl-C to stop", file=sys.stderr, flush=True)
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, old_term)
        emu.stop()
    print(f"servo-emulator: stopped after {len(emu.received)} packets", file=sys.stderr, flush=True)
    return 0

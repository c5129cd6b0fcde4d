"""``python -m core estop``: torque off on every servo of a port, from any shell."""

from __future__ import annotations

import argparse
import time


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "estop", help="emergency stop: torque off on every servo of a port",
        description="Broadcast torque off on the servo port (one packet, every servo), then read "
                    "back each profile servo's torque and force it off where it is still on. Works "
                    "while another process plays on the same port (Linux lets two processes open "
                    "it); stop that process too, or it may switch torque back on.")
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0 or an emulator pty")
    p.add_argument("--protocol", type=int, choices=(1, 2), default=None,
                   help="Dynamixel protocol (default: the robot profile's)")
    p.add_argument("--robot", default="bioloid", help="robot profile name or TOML path (servo IDs to verify)")
    p.add_argument("--baudrate", type=int, default=None, help="default: the profile's")
    p.add_argument("--timeout-ms", type=float, default=20.0,
                   help="slack on each read-back's timeout (default 20 ms: enough for an FTDI "
                        "adapter with its default 16 ms latency timer)")
    p.add_argument("--no-verify", action="store_true", help="only send the broadcast")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from core.io.dynamixel.bus import ServoBus
    from core.robot import load_profile

    profile = load_profile(args.robot)
    bus = ServoBus(args.port, profile, protocol=args.protocol, baudrate=args.baudrate,
                   latency_ms=args.timeout_ms)
    bus.open()                      # DynamixelError (a ServoBusError) -> exit 2 with the reason
    try:
        t0 = time.perf_counter()
        report = bus.torque_off_all(verify=False)
        sent_ms = (time.perf_counter() - t0) * 1000
        print(f"torque off broadcast sent on {args.port} (protocol {bus.protocol:g}, "
              f"{bus.table.model}) in {sent_ms:.2f} ms")
        if args.no_verify:
            return 0
        report = bus.torque_off_all(verify=True)
        counts: dict[str, list[int]] = {}
        for sid, outcome in report.items():
            counts.setdefault(outcome, []).append(sid)
        labels = {"off": "torque off (read back)", "forced_off": "was still on, forced off",
                  "still_on": "STILL ON", "no_answer": "no answer (not verified)"}
        for outcome in ("off", "forced_off", "still_on", "no_answer"):
            if outcome in counts:
                ids = ", ".join(map(str, counts[outcome]))
                print(f"  {labels[outcome]}: servo {ids}")
        return 1 if "still_on" in counts else 0
    finally:
        bus.close()                 # broadcasts torque off once more on the way out: harmless

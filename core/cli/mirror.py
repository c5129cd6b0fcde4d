"""``python -m core mirror --source URL --sink SPEC [--seconds S]``: the robot imitates a live performer.

source -> live angles (causal One Euro filter) -> retargeting -> the playback
engine's mirror mode -> safety layer (watchdog: tracking lost -> hold, then
ease to rest) -> sinks. Mirroring starts through the clutch: the robot ramps
from where it is to the live pose, no jump. Ctrl-C is an emergency stop;
the end of ``--seconds`` eases to rest before the sinks close.
"""

from __future__ import annotations

import argparse
import sys

from core.errors import UPGError
from core.sources.base import SourceError

#: Longest ``--watchdog`` (s). A lost performer must be noticed within a couple of seconds: the robot holds
#: after S and eases to rest 1 s later, so at most 2 s of a frozen pose (10x the 0.2 s default, room for a
#: slow or bursty source) and 3 s to rest. A larger S would in effect switch off the lost-source safety.
MAX_WATCHDOG_S = 2.0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("mirror", help="real-time imitation of a live skeleton source",
                              description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("--source", default="demo://", metavar="URL",
                   help="demo:// (default), file://PATH[?loop=1&rate=1], udp://HOST:PORT, "
                        "osc://HOST:PORT[?format=...], camera://INDEX?model=PATH")
    p.add_argument("--sink", action="append", required=True, metavar="SPEC",
                   help="mujoco | dynamixel:PORT[,protocol=1|2][,baudrate=N][,latency_ms=X]; repeat for several")
    p.add_argument("--seconds", type=float, default=None, help="mirror this long (default: until Ctrl-C)")
    p.add_argument("--robot", default="bioloid", help="robot profile name or TOML path (default bioloid)")
    p.add_argument("--rate", type=float, default=100.0, help="engine tick rate, Hz (default 100)")
    p.add_argument("--engage-speed", type=float, default=45.0, metavar="DPS",
                   help="clutch ramp speed when mirroring starts, degrees/s (default 45)")
    from core.cli.play import add_realtime_arg, in_range

    # above 0: with S = 0 every tick finds the pose stale and the robot never follows
    p.add_argument("--watchdog", type=float, default=0.2, metavar="S",
                   action=in_range(0.0, MAX_WATCHDOG_S, above=True),
                   help=f"hold when no fresh pose for S seconds, 0 < S <= {MAX_WATCHDOG_S:g} (default 0.2); "
                        "rest after 1 s more")
    # Arrival-synced ticking is the default: it cuts the pose-to-servo latency from
    # up to one tick (10 ms) to about 1 ms (bench mirror), with the same speed limits.
    p.add_argument("--arrival-sync", action=argparse.BooleanOptionalAction, default=True,
                   help="tick the engine when a pose arrives (never faster than --rate) rather than on the fixed "
                        "grid: lower latency (default on; see docs/sources.md)")
    p.add_argument("--estop-category", type=int, choices=(0, 1), default=1)
    p.add_argument("--status-every", type=float, default=1.0, metavar="S", help="status line period (0: never)")
    add_realtime_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from core.cli._engine_run import drive_engine, print_summary
    from core.cli.play import build_sink, describe_realtime
    from core.playback.engine import PlaybackEngine
    from core.robot import load_profile
    from core.sources.mirror import Mirror
    from core.sources.registry import open_source

    # written as "not x > 0" so that NaN is refused too
    if not args.rate > 0 or (args.seconds is not None and not args.seconds >= 0) or not args.engage_speed > 0:
        raise SourceError("--rate and --engage-speed must be positive, --seconds >= 0")
    profile = load_profile(args.robot)
    profile.arm_chains()        # read now: an arm chain that cannot work is said before the engine starts
    sinks = [build_sink(spec, profile) for spec in args.sink]
    source = open_source(args.source)
    engine = PlaybackEngine(profile, sinks, rate_hz=args.rate, watchdog_s=args.watchdog,
                            estop_category=args.estop_category, arrival_sync=args.arrival_sync,
                            realtime=args.realtime)
    mirror = Mirror(source, profile, engine, engage_speed_dps=args.engage_speed,
                    on_put=engine.notify_arrival if args.arrival_sync else None, inline=args.arrival_sync)
    try:
        engine.start()
    except BaseException:
        source.close()
        raise
    try:
        try:
            mirror.start(engage=True)
        except BaseException:
            engine.shutdown()          # drive_engine shuts it down otherwise
            raise
        print(f"mirroring {args.source} on {', '.join(s.name for s in sinks)} (Ctrl-C: emergency stop)", flush=True)
        print(f"  real-time scheduling: {describe_realtime(engine)}", flush=True)
        result = drive_engine(
            engine, args.seconds, args.status_every,
            lambda st: f"{st.summary()} | clutch {mirror.clutch} | {source.stats().summary()}",
            before_rest=mirror.stop, poll=lambda st: mirror.error is not None)
    finally:
        mirror.stop()
        source.close()
    state = result.state
    print_summary(engine, state)
    st = mirror.status()
    print(f"  mirror: {st['frames']} frames tracked, {st['lost_frames']} lost, {st['puts']} poses sent; "
          f"source: {st['source']}")
    if result.interrupted:
        return 130
    source.raise_if_failed()
    return mirror_failed(mirror) or result.exit_code()


def mirror_failed(mirror) -> int:
    """0 when the mirror ran to the end; else print why it stopped: 2 for bad input (a rig it cannot
    track), 1 for any other failure."""
    if mirror.error is None:
        return 0
    print(f"error: mirroring stopped: {mirror.error}", file=sys.stderr, flush=True)
    return 2 if isinstance(mirror.error, UPGError) else 1

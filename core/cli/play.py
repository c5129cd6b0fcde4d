"""``python -m core play MOTION --sink ...``: play a learned motion on the preview and/or the robot.

Every tick goes through the playback engine's safety layer (limits, velocity
clamps, e-stop latch, fault path). Ctrl-C is an emergency stop (then exit);
the end of ``--seconds`` eases the robot to its rest pose before closing
(closing a servo sink torques it off).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from core.errors import InputFormatError, UPGError
from core.robot import RobotProfile, load_profile


class SinkSpecError(UPGError):
    """A ``--sink`` value is malformed or names an output that is not available."""


def parse_sink_spec(spec: str) -> tuple[str, str | None, dict[str, str]]:
    """``mujoco`` or ``dynamixel:PORT[,protocol=1][,baudrate=N][,latency_ms=X]`` -> (kind, port, options).

    Raises
    ------
    SinkSpecError
        Unknown kind, missing port, or an option that is not ``key=value``.
    """
    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    if kind == "mujoco":
        if rest:
            raise SinkSpecError(f"--sink {spec!r}: 'mujoco' takes no port")
        return kind, None, {}
    if kind != "dynamixel":
        raise SinkSpecError(f"--sink {spec!r}: expected 'mujoco' or 'dynamixel:PORT[,protocol=1]'")
    port, *opts = rest.split(",")
    if not port:
        raise SinkSpecError(f"--sink {spec!r}: 'dynamixel' needs a port, e.g. dynamixel:/dev/ttyUSB0")
    options: dict[str, str] = {}
    for opt in opts:
        key, eq, value = opt.partition("=")
        if not eq or key.strip() not in ("protocol", "baudrate", "latency_ms"):
            raise SinkSpecError(f"--sink {spec!r}: option {opt!r} is not protocol=1|2, baudrate=N or latency_ms=X")
        options[key.strip()] = value.strip()
    if "protocol" in options and options["protocol"] not in ("1", "2", "1.0", "2.0"):
        raise SinkSpecError(f"--sink {spec!r}: protocol must be 1 or 2, got {options['protocol']!r}")
    if "baudrate" in options and not options["baudrate"].isdigit():
        raise SinkSpecError(f"--sink {spec!r}: baudrate must be an integer, got {options['baudrate']!r}")
    if "latency_ms" in options:
        try:
            ok = float(options["latency_ms"]) >= 0
        except ValueError:
            ok = False
        if not ok:
            raise SinkSpecError(f"--sink {spec!r}: latency_ms must be a number >= 0, got {options['latency_ms']!r}")
    return kind, port, options


def build_sink(spec: str, profile: RobotProfile):
    """Make the sink a ``--sink`` value names (not opened yet: the engine opens it)."""
    kind, port, options = parse_sink_spec(spec)
    if kind == "mujoco":
        try:
            from core.io.mujoco_sink import MujocoSink
        except ImportError as exc:
            raise SinkSpecError(f"--sink mujoco is not available: {exc}") from None
        return MujocoSink(profile)
    try:
        from core.io.dynamixel.sink import DynamixelSink
    except ImportError as exc:
        raise SinkSpecError(f"--sink dynamixel is not available: {exc}") from None
    extra = {}
    if "latency_ms" in options:
        # The status-read budget of a tick must cover the longer reply timeout, or no status is read.
        latency = float(options["latency_ms"])
        extra = {"latency_ms": latency, "tick_budget_s": 0.005 + latency / 1000.0}
    return DynamixelSink(port, profile, protocol=float(options["protocol"]) if "protocol" in options else None,
                         baudrate=int(options["baudrate"]) if "baudrate" in options else None, **extra)


def load_motion(path_text: str, profile: RobotProfile):
    """Read a learned-motion JSON (size, encoding, nesting and playback bounds checked) for the robot."""
    from core.io.motion_json import read_motion_json

    path = Path(path_text)
    motion = read_motion_json(path)
    unknown = [n for n in motion.joint_names if n not in profile.joint_names]
    if unknown:
        raise InputFormatError(f"motion joints {', '.join(unknown)} are not joints of robot {profile.name!r}", path)
    return motion


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("play", help="play a learned motion on the MuJoCo preview and/or the robot",
                              description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("motion", metavar="MOTION", help="learned-motion JSON file")
    p.add_argument("--sink", action="append", required=True, metavar="SPEC",
                   help="mujoco | dynamixel:PORT[,protocol=1|2][,baudrate=N][,latency_ms=X] (X: extra slack "
                        "on servo reply timeouts for slow adapters or loaded machines); repeat for several")
    p.add_argument("--seconds", type=float, default=None,
                   help="play this long, then ease to rest (default: the motion's duration with --once, "
                        "else until Ctrl-C)")
    p.add_argument("--once", action="store_true", help="play the motion once instead of looping")
    p.add_argument("--sustain", type=float, default=None, metavar="SECONDS",
                   help="play the intro, hold the loop as a limit cycle for SECONDS (inf: until Ctrl-C or an "
                        "emergency stop), then finish into the outro and ease to rest")
    p.add_argument("--amplitude", type=float, default=1.0, help="amplitude scale (default 1)")
    p.add_argument("--tempo", type=float, default=1.0, help="tempo scale (default 1)")
    p.add_argument("--offset", type=float, default=0.0, help="offset added to every goal, degrees (default 0)")
    p.add_argument("--rate", type=float, default=100.0, help="engine tick rate, Hz (default 100)")
    p.add_argument("--estop-category", type=int, choices=(0, 1), default=1,
                   help="0: torque off at once; 1: controlled stop, hold, then torque off (default)")
    p.add_argument("--robot", default="bioloid", help="robot profile name or TOML path (default bioloid)")
    p.add_argument("--status-every", type=float, default=1.0, metavar="S",
                   help="print a status line every S seconds (0: never)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from core.playback.engine import PlaybackEngine

    if args.rate <= 0 or (args.seconds is not None and args.seconds < 0):
        raise SinkSpecError("--rate must be positive and --seconds >= 0")
    profile = load_profile(args.robot)
    motion = load_motion(args.motion, profile)
    sinks = [build_sink(spec, profile) for spec in args.sink]
    if args.sustain is not None and (args.once or not args.sustain >= 0):
        raise SinkSpecError("--sustain takes SECONDS >= 0 (or inf) and cannot be combined with --once")
    if args.sustain is not None and not motion.has_loop:
        print(f"note: {args.motion} has no loop section to sustain; it plays once", flush=True)
    engine = PlaybackEngine(profile, sinks, rate_hz=args.rate, estop_category=args.estop_category)
    seconds = args.seconds if args.seconds is not None else (motion.duration if args.once else None)
    poll = None
    if args.sustain is not None:
        poll = SustainScript(engine, args.sustain)
    engine.start()
    try:
        for setter, value in ((engine.set_amplitude, args.amplitude), (engine.set_tempo, args.tempo),
                              (engine.set_offset, args.offset)):
            setter(value).result(5)
        if args.sustain is not None:
            engine.hold_loop(True).result(5)
        engine.play(motion, loop=not args.once and args.sustain is None, name=Path(args.motion).stem).result(5)
        print(f"playing {args.motion} on {', '.join(s.name for s in sinks)} at {args.rate:g} Hz "
              f"(Ctrl-C: emergency stop)", flush=True)
    except BaseException:
        engine.shutdown()
        raise
    state, interrupted = drive_engine(engine, seconds, args.status_every, lambda st: st.summary(), poll=poll)
    _print_summary(engine, state)
    if interrupted:
        return 130
    return 1 if state.estop_latched or any(f.fatal for f in state.fault_log) else 0


class SustainScript:
    """``--sustain``: once the loop is held, keep it ``seconds``, then finish; done when the motion has ended.

    Called with each engine state by :func:`drive_engine` (``poll``); returns True when done.
    """

    def __init__(self, engine, seconds: float) -> None:
        self.engine = engine
        self.seconds = float(seconds)
        self.held_since: float | None = None
        self.finishing = False

    def __call__(self, state) -> bool:
        now = time.monotonic()
        if state.mode != "play":
            return True                      # the motion has ended (or never had a loop to hold)
        if not self.finishing and state.holding:
            if self.held_since is None:
                self.held_since = now
                print(f"holding the loop (section {state.section}) for {self.seconds:g} s", flush=True)
            if now - self.held_since >= self.seconds:
                self.finishing = True
                self.engine.finish().result(5)
                print("finishing into the outro", flush=True)
        return False


def drive_engine(engine, seconds: float | None, status_every: float, status_line,
                 before_rest=lambda: None, poll=None) -> tuple:
    """Run a started engine until ``seconds`` pass (None: until Ctrl-C) or an e-stop latches.

    Prints ``status_line(state)`` every ``status_every`` s (0: never); ``poll(state)``
    (optional) is called each time round and ends the run when it returns True. At the end
    ``before_rest()`` runs (e.g. stop feeding live targets), then the robot eases
    to rest; Ctrl-C is an emergency stop. A latched category-1 stop is given time
    to finish its hold before the sinks close; the engine is shut down.

    Returns
    -------
    (EngineState, bool)
        The final state, and whether Ctrl-C ended the run.
    """
    interrupted = False
    try:
        start = time.monotonic()
        next_status = start + status_every if status_every > 0 else float("inf")
        while seconds is None or time.monotonic() - start < seconds:
            state = engine.state
            if state.estop_latched:
                break
            if poll is not None and poll(state):
                break
            now = time.monotonic()
            if now >= next_status:
                print(status_line(state), flush=True)
                next_status = now + status_every
            time.sleep(0.02)
        before_rest()
        if not engine.state.estop_latched:
            engine.stop().result(5)
            engine.wait_until(lambda s: s.mode == "hold" or s.estop_latched, 10.0)
    except KeyboardInterrupt:
        interrupted = True
        engine.emergency_stop("Ctrl-C").result(5)
    finally:
        before_rest()
        if engine.state.estop_latched and engine.running:
            engine.wait_until(lambda s: s.stop_phase == "torque_off", engine.safety.config.torque_off_delay_s + 1.0)
        state = engine.state
        engine.shutdown()
    return state, interrupted


def _print_summary(engine, state) -> None:
    stats = engine.final_stats()
    print("summary: " + stats.summary())
    print(f"  safety: {state.counters['limit_clips']} limit clips, {state.counters['velocity_clamps']} "
          f"velocity clamps, {state.counters['nan_holds']} NaN holds")
    if state.estop_latched:
        print(f"  EMERGENCY STOP: {state.estop_reason}")
    for f in state.fault_log:
        print(f"  fault at t={f.t:.2f}s: {f}" + ("" if f.fatal else " (not fatal)"))
    if not state.fault_log:
        print("  no faults")
    sys.stdout.flush()

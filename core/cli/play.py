"""``python -m core play MOTION --sink ...``: play a learned motion on the preview and/or the robot.

MOTION is a learned-motion JSON file or ``LIB::NAME``, a motion of a library.

Every tick goes through the playback engine's safety layer (limits, velocity
clamps, e-stop latch, fault path). Ctrl-C is an emergency stop (then exit);
the end of ``--seconds`` eases the robot to its rest pose before closing
(closing a servo sink torques it off). The run always ends with torque off,
also when the engine thread is stuck (see ``core/cli/_engine_run.py``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from core.errors import InputFormatError, UPGError
from core.robot import RobotProfile, load_profile


class SinkSpecError(UPGError):
    """A ``--sink`` value is malformed or names an output that is not available."""


# Live modulation ranges: those of the control room's Transport sliders (app/widgets/transport.py SLIDERS),
# so the command line plays nothing the GUI could not. Outside them the safety layer only clamps: the
# robot thrashes at its speed limits (tempo) or sits on its joint limits (amplitude, offset).
AMPLITUDE_RANGE = (0.0, 2.0)
TEMPO_RANGE = (0.25, 2.0)
OFFSET_RANGE_DEG = (-30.0, 30.0)
#: Largest ``latency_ms`` of a servo sink: the FTDI latency timer's own maximum (255 ms). More slack than any
#: adapter buffers only delays noticing a silent servo (an infinite one would never notice it).
MAX_SINK_LATENCY_MS = 255.0


def in_range(low: float, high: float, *, above: bool = False) -> type[argparse.Action]:
    """An argparse action that refuses a value outside ``[low, high]`` (``(low, high]`` with ``above``).

    NaN and infinities are refused too. The refusal is argparse's own (one line naming the option and
    the range, exit code 2), before any file, port or engine is opened. Use with ``type=float`` or
    ``type=int``; ``high=math.inf`` leaves the top open.
    """
    lowest = f"above {low:g}" if above else f">= {low:g}"
    wanted = lowest if math.isinf(high) else (f"above {low:g} and at most {high:g}" if above
                                              else f"between {low:g} and {high:g}")

    class InRange(argparse.Action):
        def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, value: float,
                     option_string: str | None = None) -> None:
            fits = math.isfinite(value) and (value > low if above else value >= low) and value <= high
            if not fits:
                parser.error(f"{option_string} must be {wanted}, got {value:g}")
            setattr(namespace, self.dest, value)

    return InRange


def offset_spec(text: str) -> float | dict[str, float]:
    """``--offset``: ``DEG`` (a number) or ``JOINT=DEG[,JOINT=DEG ...]``, each in :data:`OFFSET_RANGE_DEG`.

    Raises
    ------
    argparse.ArgumentTypeError
        Malformed, not finite, or outside the range (argparse says it with the option's name).
    """
    low, high = OFFSET_RANGE_DEG

    def degrees(value: str, what: str) -> float:
        try:
            deg = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number of degrees, got {value!r}") from None
        if not (math.isfinite(deg) and low <= deg <= high):
            raise argparse.ArgumentTypeError(f"--offset must be between {low:g} and {high:g}, got {deg:g}")
        return deg

    if "=" not in text:
        return degrees(text, "--offset")
    out: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        if not sep or not name.strip():
            raise argparse.ArgumentTypeError(f"--offset {text!r}: expected JOINT=DEG[,JOINT=DEG ...]")
        out[name.strip()] = degrees(value.strip(), f"--offset {name.strip()}")
    return out


def offset_vector(spec: float | dict[str, float], motion, profile: RobotProfile) -> np.ndarray:
    """One offset per profile joint, shape (n_joints,): a scalar on the motion's moving joints only
    (what the player does with a scalar; resolved here so the engine holds what was asked).

    Raises
    ------
    UPGError
        A named joint is not one of the robot's.
    """
    import numpy as np

    names = profile.joint_names
    out = np.zeros(len(names))
    if isinstance(spec, dict):
        for joint, deg in spec.items():
            if joint not in names:
                raise UPGError(f"--offset: {joint!r} is not a joint of robot {profile.name!r} "
                               f"(joints: {', '.join(names)})")
            out[names.index(joint)] = deg
        return out
    moving = set(motion.moving_joint_names())
    return np.array([spec if n in moving else 0.0 for n in names])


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
            ok = 0 <= float(options["latency_ms"]) <= MAX_SINK_LATENCY_MS     # also refuses NaN and inf
        except ValueError:
            ok = False
        if not ok:
            raise SinkSpecError(f"--sink {spec!r}: latency_ms must be a number between 0 and "
                                f"{MAX_SINK_LATENCY_MS:g}, got {options['latency_ms']!r}")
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
        from core.io.dynamixel.sink import sink_for_port
    except ImportError as exc:
        raise SinkSpecError(f"--sink dynamixel is not available: {exc}") from None
    extra = {}
    if "latency_ms" in options:
        # The status-read budget of a tick must cover the longer reply timeout, or no status is read.
        latency = float(options["latency_ms"])
        extra = {"latency_ms": latency, "tick_budget_s": 0.005 + latency / 1000.0}
    # A pty is an emulator: its looser timeouts (the app uses the same, see sink_for_port).
    return sink_for_port(port, profile, protocol=float(options["protocol"]) if "protocol" in options else None,
                         baudrate=int(options["baudrate"]) if "baudrate" in options else None, **extra)


def load_motion(path_text: str, profile: RobotProfile):
    """A learned motion for the robot: a JSON file (size, encoding, nesting and playback bounds checked)
    or ``LIB::NAME``, a motion of a library (what ``train -o LIB::NAME`` writes)."""
    from core.io.library.transfer import is_library_spec, library_model, load_library_motion
    from core.io.motion_json import read_motion_json

    learned_for = None
    if is_library_spec(path_text):
        library, name = load_library_motion(path_text)
        motion = library_model(library, name, path_text)
        learned_for = library.get(name).robot_profile
        if name in library.sounds:
            print(f"note: {path_text} has a soundtrack; play does not play sound "
                  f"(`python -m core show {path_text} --sink ...` plays both)", flush=True)
        where = path_text
    else:
        where = Path(path_text)
        motion = read_motion_json(where)
    unknown = [n for n in motion.joint_names if n not in profile.joint_names]
    if unknown:
        raise InputFormatError(f"motion joints {', '.join(unknown)} are not joints of robot {profile.name!r}", where)
    learned_for = learned_for or motion.meta.get("robot_profile")
    if learned_for and learned_for != profile.name:
        # Same joint names, another robot: its angles mean that robot's poses (a mirrored elbow's
        # -115 was clipped to the Bioloid's 0). Said, not refused: the safety layer's limits hold.
        print(f"warning: {path_text} was learned for robot {learned_for!r} and plays on {profile.name!r} "
              f"(its joint names match; {profile.name!r}'s limits apply): give --robot {learned_for} "
              "if that is the robot on the port", file=sys.stderr, flush=True)
    return motion


def motion_label(spec: str) -> str:
    """What the engine calls the motion: NAME of ``LIB::NAME``, else the file's stem."""
    from core.io.library.transfer import is_library_spec, parse_spec

    return parse_spec(spec)[1] if is_library_spec(spec) else Path(spec).stem


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("play", help="play a learned motion on the MuJoCo preview and/or the robot",
                              description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("motion", metavar="MOTION", help="learned-motion JSON file, or LIB::NAME (a library motion)")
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
    p.add_argument("--amplitude", type=float, default=1.0, action=in_range(*AMPLITUDE_RANGE),
                   help="amplitude scale, %g-%g (default 1)" % AMPLITUDE_RANGE)
    p.add_argument("--tempo", type=float, default=1.0, action=in_range(*TEMPO_RANGE),
                   help="tempo scale, %g-%g (default 1)" % TEMPO_RANGE)
    p.add_argument("--offset", type=offset_spec, default=0.0, metavar="DEG|JOINT=DEG[,...]",
                   help="degrees added to every goal, %g..%g: DEG for every joint the motion moves (joints "
                        "it holds still, such as a standing robot's legs, keep their pose), or JOINT=DEG,... "
                        "for named joints only (default 0)" % OFFSET_RANGE_DEG)
    p.add_argument("--rate", type=float, default=100.0, help="engine tick rate, Hz (default 100)")
    p.add_argument("--estop-category", type=int, choices=(0, 1), default=1,
                   help="0: torque off at once; 1: controlled stop, hold, then torque off (default)")
    p.add_argument("--robot", default="bioloid", help="robot profile name or TOML path (default bioloid)")
    p.add_argument("--status-every", type=float, default=1.0, metavar="S",
                   help="print a status line every S seconds (0: never)")
    add_realtime_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from core.cli._engine_run import await_engine, drive_engine, print_summary
    from core.playback.engine import PlaybackEngine

    if not args.rate > 0 or (args.seconds is not None and not args.seconds >= 0):
        raise SinkSpecError("--rate must be positive and --seconds >= 0")
    profile = load_profile(args.robot)
    motion = load_motion(args.motion, profile)
    if args.sustain is not None and (args.once or not args.sustain >= 0):
        raise SinkSpecError("--sustain takes SECONDS >= 0 (or inf) and cannot be combined with --once")
    if args.sustain is not None and not motion.has_loop:
        print(f"note: {args.motion} has no loop section to sustain; it plays once", flush=True)
    offsets = offset_vector(args.offset, motion, profile)    # a bad joint name is said before any port opens
    sinks = [build_sink(spec, profile) for spec in args.sink]
    engine = PlaybackEngine(profile, sinks, rate_hz=args.rate, estop_category=args.estop_category,
                            realtime=args.realtime)
    seconds = args.seconds if args.seconds is not None else (motion.duration if args.once else None)
    poll = SustainScript(engine, args.sustain) if args.sustain is not None else None
    engine.start()
    try:
        for what, setter, value in (("set amplitude", engine.set_amplitude, args.amplitude),
                                    ("set tempo", engine.set_tempo, args.tempo),
                                    ("set offset", engine.set_offset, offsets)):
            await_engine(engine, setter(value), what)
        if args.sustain is not None:
            await_engine(engine, engine.hold_loop(True), "hold the loop")
        await_engine(engine, engine.play(motion, loop=not args.once and args.sustain is None,
                                         name=motion_label(args.motion)), "play")
        print(f"playing {args.motion} on {', '.join(s.name for s in sinks)} at {args.rate:g} Hz "
              f"(Ctrl-C: emergency stop)", flush=True)
        print(f"  real-time scheduling: {describe_realtime(engine)}", flush=True)
    except KeyboardInterrupt as exc:
        # Ctrl-C, SIGTERM or SIGHUP before the run loop took over: the same emergency stop as in it
        engine.emergency_stop_sync(getattr(exc, "reason", "Ctrl-C"))
        engine.shutdown()
        print_summary(engine, engine.state)
        return 130
    except BaseException:
        engine.shutdown()
        raise
    result = drive_engine(engine, seconds, args.status_every, lambda st: st.summary(), poll=poll)
    print_summary(engine, result.state)
    return result.exit_code()


class SustainScript:
    """``--sustain``: once the loop is held, keep it ``seconds``, then finish; done when the motion has ended.

    Called with each engine state by :func:`~core.cli._engine_run.drive_engine` (``poll``); returns True when done.
    """

    def __init__(self, engine, seconds: float) -> None:
        self.engine = engine
        self.seconds = float(seconds)
        self.held_since: float | None = None
        self.finishing = False
        self.seen_playing = False

    def __call__(self, state) -> bool:
        from core.cli._engine_run import await_engine

        now = time.monotonic()
        if state.mode != "play":
            # the motion has ended, once it was seen playing (the first states may still be
            # the ones published before the engine thread took the play command)
            return self.seen_playing
        self.seen_playing = True
        if not self.finishing and state.holding:
            if self.held_since is None:
                self.held_since = now
                how_long = f"for {self.seconds:g} s" if math.isfinite(self.seconds) else \
                    "until Ctrl-C or an emergency stop"
                print(f"holding the loop (section {state.section}) {how_long}", flush=True)
            if now - self.held_since >= self.seconds:
                self.finishing = True
                await_engine(self.engine, self.engine.finish(), "finish")
                print("finishing into the outro", flush=True)
        return False


def describe_realtime(engine) -> str:
    """``granted (SCHED_FIFO priority 10)``, or why not, for the start-up line."""
    st = engine.state.realtime
    if st.startswith("refused"):
        return st + ": the loop runs at normal priority and its timing suffers when the machine is busy"
    if st.startswith("off"):
        return "off (--no-realtime)"
    return st


def add_realtime_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                   help="ask for SCHED_FIFO scheduling for the engine's loop thread where the system allows it "
                        "(root, CAP_SYS_NICE or an rtprio limit); the output says whether it was granted "
                        "(default on; --no-realtime: normal priority)")


def drive_engine(*args, **kwargs):
    """Moved to :func:`core.cli._engine_run.drive_engine` (kept here for callers of the old name)."""
    from core.cli._engine_run import drive_engine as run_engine

    return run_engine(*args, **kwargs)

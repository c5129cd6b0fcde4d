"""``python -m core game --library LIB [--mode command|copy|free] --source URL --sink SPEC``: the puppetry game.

* ``--teach-demo`` stores the demo performer's vocabulary (5 gestures x 3 takes,
  plus idle/random takes) in LIB; ``--bind GESTURE=MOTION`` (or ``=stop``,
  ``=none``) edits the Command table. Both save LIB atomically.
* ``--mode command``: spotted gestures play their bound motions through the
  playback engine and its safety layer (refused while the e-stop is latched).
* ``--mode copy``: the robot plays each motion of ``--motions`` once; the
  player imitates; each gets a score 0-100 with a per-joint breakdown, then
  the round's total.
* ``--mode free``: the player drives the robot by mirroring (clutch; no
  skeleton for 1 s -> rest, the engine's watchdog).

Ctrl-C is an emergency stop; the end of ``--seconds`` eases the robot to rest.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from core.errors import UPGError


class GameError(UPGError):
    """A game cannot start (no vocabulary, an unknown gesture or motion in --bind / --motions)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("game", help="the puppetry game: gesture commands, copy me, free mirroring",
                              description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("--library", required=True, metavar="LIB", help="motion library holding motions and gestures")
    p.add_argument("--mode", choices=("command", "copy", "free"), default=None,
                   help="game mode to run (default: only apply --teach-demo / --bind and list the vocabulary)")
    p.add_argument("--source", default="demo://?script=gestures", metavar="URL",
                   help="live skeleton source (default: the demo performing its gesture script)")
    p.add_argument("--sink", action="append", default=None, metavar="SPEC",
                   help="mujoco | dynamixel:PORT[,protocol=1|2][,baudrate=N][,latency_ms=X]; repeat for several")
    p.add_argument("--seconds", type=float, default=None, help="run this long (default: until Ctrl-C / round end)")
    p.add_argument("--teach-demo", action="store_true", help="store the demo performer's gesture vocabulary")
    p.add_argument("--bind", action="append", default=[], metavar="GESTURE=MOTION",
                   help="bind a gesture to a motion, to 'stop' or to 'none' (repeatable)")
    p.add_argument("--motions", default=None, metavar="A,B,...",
                   help="copy mode: the motions of the round (default: every motion with a model)")
    p.add_argument("--robot", default="bioloid", help="robot profile name or TOML path (default bioloid)")
    p.add_argument("--estop-category", type=int, choices=(0, 1), default=1)
    from core.cli.play import add_realtime_arg
    add_realtime_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from core.io.library import Library

    if not Path(args.library).exists() and not args.teach_demo and args.mode != "free":
        # a mistyped path would read as an empty vocabulary; only --teach-demo creates a library here
        raise GameError(f"{args.library}: no such library (--teach-demo creates one with the demo's gestures; "
                        "motions go in with train/record -o LIB::NAME)")
    lib = Library.open_or_create(args.library)
    changed = _edit_vocabulary(lib, args)
    if changed:
        lib.save()
        print(f"saved {args.library}")
    _print_vocabulary(lib)
    if args.mode is None:
        return 0
    if not args.sink:
        raise GameError("--mode needs at least one --sink (mujoco or dynamixel:PORT)")
    if args.seconds is not None and args.seconds < 0:
        raise GameError("--seconds must be >= 0")
    return {"command": _run_command, "copy": _run_copy, "free": _run_free}[args.mode](args, lib)


def _edit_vocabulary(lib, args) -> bool:
    from core.game.vocabulary import STOP_RESPONSE

    changed = False
    if args.teach_demo:
        from core.game.demo_gestures import teaching_vocabulary

        old = lib.gestures.bindings()
        lib.gestures = teaching_vocabulary()
        for c in lib.gestures.classes:
            c.response = old.get(c.name)
        changed = True
    for spec in args.bind:
        gesture, eq, target = spec.partition("=")
        gesture, target = gesture.strip(), target.strip()
        if not eq or not gesture or not target:
            raise GameError(f"--bind {spec!r}: expected GESTURE=MOTION, GESTURE=stop or GESTURE=none")
        cls = lib.gestures.get(gesture)
        if target == "stop":
            cls.response = STOP_RESPONSE
        elif target == "none":
            cls.response = None
        else:
            lib.get(target)  # LibraryError naming the motions if absent
            cls.response = target
        changed = True
    if changed:
        lib.mark_dirty()
    return changed


def _print_vocabulary(lib) -> None:
    from core.game.vocabulary import STOP_RESPONSE

    v = lib.gestures
    if not v:
        print("gesture vocabulary: empty (--teach-demo stores the demo's, or teach gestures in the app)")
        return
    print(f"gesture vocabulary: {len(v.classes)} gestures, {len(v.null_takes)} null takes")
    for c in v.classes:
        resp = "stop" if c.response == STOP_RESPONSE else (c.response or "-")
        print(f"  {c.name:12s} {len(c.takes)} takes{' symmetric' if c.symmetric else ''} -> {resp}")


def _engine(args, watchdog_s: float = 0.2):
    from core.cli.play import build_sink
    from core.playback.engine import PlaybackEngine
    from core.robot import load_profile

    profile = load_profile(args.robot)
    sinks = [build_sink(spec, profile) for spec in args.sink]
    engine = PlaybackEngine(profile, sinks, estop_category=args.estop_category, realtime=args.realtime,
                            watchdog_s=watchdog_s)
    return profile, engine


def _spotter(lib):
    from core.game.spotter import GestureSpotter, train_spotter_recogniser

    v = lib.gestures
    if not v.classes or not v.null_takes:
        raise GameError("the library's gesture vocabulary needs gestures and idle/random (null) takes: "
                        "use --teach-demo or teach them in the app")
    t0 = time.perf_counter()
    recogniser, lengths = train_spotter_recogniser(v.training_takes(), v.symmetric_names())
    print(f"recogniser trained on {len(v.training_takes())} takes in {time.perf_counter() - t0:.2f} s "
          f"(windows {', '.join(f'{x:g}' for x in lengths)} s)", flush=True)
    return GestureSpotter(recogniser, lengths)


def _run_command(args, lib) -> int:
    from core.cli._engine_run import drive_engine, print_summary
    from core.game.modes import CommandMode, GameRunner
    from core.sources.registry import open_source

    spotter = _spotter(lib)
    _profile, engine = _engine(args)
    mode = CommandMode(spotter, engine, lib.get, lib.gestures.bindings())
    engine.start()
    source = open_source(args.source)
    runner = GameRunner(source, mode, on_result=lambda outs: [print(o.summary(), flush=True) for o in outs])
    runner.start()
    print(f"command mode on {args.source} (Ctrl-C: emergency stop)", flush=True)
    try:
        result = drive_engine(engine, args.seconds, 0.0, lambda st: st.summary(), before_rest=runner.stop)
    finally:
        runner.stop()
        source.close()
    print_summary(engine, result.state)
    played = sum(o.action == "play" for o in mode.log)
    print(f"  game: {len(mode.log)} gestures, {played} motions played, "
          f"{sum(o.action == 'refused' for o in mode.log)} refused")
    return result.exit_code()


def _run_copy(args, lib) -> int:
    from core.cli._engine_run import await_engine, print_summary
    from core.game.copy_me import CopyError, CopyRound, motion_reference
    from core.game.modes import GameRunner, LiveCopyScorer
    from core.sources.registry import open_source

    names = [n.strip() for n in args.motions.split(",")] if args.motions else \
        [m.name for m in lib if m.model is not None]
    if not names:
        raise GameError("copy mode needs motions with a learned model in the library (or --motions)")
    motions = [lib.get(n) for n in names]
    for m in motions:
        if m.model is None:
            raise GameError(f"copy mode: motion {m.name!r} has no learned model (train it first)")
        try:
            m.played_model()
        except ValueError as exc:
            raise GameError(f"copy mode: motion {m.name!r}: {exc}") from None
    profile, engine = _engine(args)
    refs = [motion_reference(m, profile) for m in motions]
    engine.start()
    source = open_source(args.source)
    rnd = CopyRound(names)
    try:
        for motion, ref in zip(motions, refs):
            if engine.state.estop_latched:
                break
            scorer = LiveCopyScorer(ref, profile)
            runner = GameRunner(source, scorer, on_result=lambda s: print(f"  live score {s.total:.0f}", flush=True))
            source.drain()
            runner.start()
            await_engine(engine, engine.play(motion.played_model(), loop=False, name=motion.name), "play")
            print(f"copy me: {motion.name!r} ({motion.model.duration:.1f} s)", flush=True)
            deadline = time.monotonic() + motion.model.duration + 1.0
            while time.monotonic() < deadline and not engine.state.estop_latched:
                time.sleep(0.05)
            runner.stop()
            if engine.state.estop_latched:      # the stop cut the demonstration short: no score
                print(f"  {motion.name!r} stopped by the emergency stop: not scored", flush=True)
                break
            try:
                score = scorer.final()
            except CopyError as exc:
                print(f"  no score: {exc}")
                continue
            rnd.add(score)
            print(f"  score {score.total:.0f} / 100: " + ", ".join(f"{j} {v:.0f}" for j, v in score.per_joint.items()))
        print(f"round: {len(rnd.scores)} of {len(names)} motions, total {rnd.total:.0f} / {100 * len(names)}")
        if not engine.state.estop_latched:
            engine.stop().result(5)
            engine.wait_until(lambda s: s.mode == "hold" or s.estop_latched, 10.0)
    except KeyboardInterrupt:
        engine.emergency_stop_sync("Ctrl-C")
    finally:
        source.close()
        engine.shutdown()
    print_summary(engine, engine.state)
    return 1 if engine.state.estop_latched else 0


def _run_free(args, lib) -> int:
    from core.cli._engine_run import drive_engine, print_summary
    from core.cli.mirror import mirror_failed
    from core.sources.mirror import Mirror
    from core.sources.registry import open_source

    profile, engine = _engine(args)
    source = open_source(args.source)
    mirror = Mirror(source, profile, engine)
    engine.start()
    try:
        mirror.start(engage=True)
        print(f"free mode: mirroring {args.source} (Ctrl-C: emergency stop)", flush=True)
        result = drive_engine(engine, args.seconds, 1.0, lambda st: f"{st.summary()} | clutch {mirror.clutch}",
                              before_rest=mirror.stop, poll=lambda st: mirror.error is not None)
    finally:
        mirror.stop()
        source.close()
    print_summary(engine, result.state)
    return 130 if result.interrupted else (mirror_failed(mirror) or result.exit_code())

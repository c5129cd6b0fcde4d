"""``python -m core show LIB::NAME --sink ...``: play a show (or one motion) with its sound, speech and voice commands.

NAME is a show of the library, or a motion (played once with its soundtrack).
Every command goes through the playback engine's safety layer; Ctrl-C is an
emergency stop, as for ``play``. Also: ``--list-devices`` (sound outputs),
``LIB::MOTION --set-sound FILE`` / ``--remove-sound`` (a motion's
soundtrack), ``LIB::SHOW --define MOTION [MOTION ...] [--say N:AT:[VOICE:]TEXT]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

from core.errors import UPGError

# --envelope bounds an operator would use. The level is the RMS of full scale (0..1; loud speech about 0.1):
# a gain of 1000 deg per unit already moves a joint 10 deg on quiet speech (0.01, -40 dBFS); beyond that the
# channel is a switch flipping between min and max on every syllable and on noise, the joint thrashing at its
# speed limit. Angles beyond +-180 deg are no joint's; a follower slower than 10 s follows no speech.
ENVELOPE_MAX_GAIN_DEG = 1000.0
ENVELOPE_MAX_ANGLE_DEG = 180.0
ENVELOPE_MAX_TIME_S = 10.0
#: --envelope option -> (EnvelopeMapping field, lowest, highest)
ENVELOPE_OPTIONS = {
    "gain": ("gain_deg", -ENVELOPE_MAX_GAIN_DEG, ENVELOPE_MAX_GAIN_DEG),
    "offset": ("offset_deg", -ENVELOPE_MAX_ANGLE_DEG, ENVELOPE_MAX_ANGLE_DEG),
    "min": ("min_deg", -ENVELOPE_MAX_ANGLE_DEG, ENVELOPE_MAX_ANGLE_DEG),
    "max": ("max_deg", -ENVELOPE_MAX_ANGLE_DEG, ENVELOPE_MAX_ANGLE_DEG),
    "attack": ("attack_s", 0.0, ENVELOPE_MAX_TIME_S),
    "release": ("release_s", 0.0, ENVELOPE_MAX_TIME_S),
}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("show", help="play a show or a motion with its soundtrack; manage sounds and shows",
                              description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("target", nargs="?", metavar="LIB::NAME", help="library file and show or motion name")
    p.add_argument("--sink", action="append", default=[], metavar="SPEC",
                   help="mujoco | dynamixel:PORT[,...] (as for play); repeat for several")
    p.add_argument("--audio", default="portaudio", metavar="OUT",
                   help="wav:FILE (no sound card needed), portaudio (the default output), portaudio:N or "
                        "portaudio:NAME (see --list-devices), none (default portaudio)")
    p.add_argument("--list-devices", action="store_true", help="list the sound output devices and exit")
    p.add_argument("--set-sound", metavar="FILE", help="give motion NAME this soundtrack (WAV, FLAC, OGG, MP3)")
    p.add_argument("--remove-sound", action="store_true", help="remove motion NAME's soundtrack")
    p.add_argument("--define", nargs="+", metavar="MOTION", help="store show NAME as these motions, in order")
    p.add_argument("--say", action="append", default=[], metavar="N:AT:[VOICE:]TEXT",
                   help="with --define: item N (1-based) speaks TEXT at AT seconds")
    p.add_argument("--voice-input", metavar="SRC",
                   help="listen for voice commands: mic, mic:DEVICE, file:PATH or http://PHONE:PORT/audio.wav "
                        "(a phone's WAV stream)")
    p.add_argument("--stop-word", default="stop",
                   help="word or phrase that latches the emergency stop (default stop; a two-word phrase such as "
                        "'robot stop' misfires far less, see docs/sound.md)")
    p.add_argument("--stop-threshold", type=float, metavar="T",
                   help="keyword threshold of the stop phrase, between 0 and 1 (smaller spots more and misfires "
                        "more; default by the phrase's length, e.g. 1e-20 for 'stop', 1e-30 for 'robot stop')")
    p.add_argument("--envelope", metavar="JOINT[,gain=G][,offset=O][,min=A][,max=B]", action=EnvelopeSpec,
                   help="drive JOINT from the soundtrack's envelope (degrees: offset + gain x RMS, clipped to "
                        f"min..max); |G| <= {ENVELOPE_MAX_GAIN_DEG:g}, O, A, B within "
                        f"+-{ENVELOPE_MAX_ANGLE_DEG:g}, attack= and release= 0-{ENVELOPE_MAX_TIME_S:g} s")
    p.add_argument("--robot", default="bioloid", help="robot profile name or TOML path (default bioloid)")
    p.add_argument("--estop-category", type=int, choices=(0, 1), default=1)
    p.add_argument("--rate", type=float, default=100.0, help="engine tick rate, Hz (default 100)")
    p.add_argument("--status-every", type=float, default=1.0, metavar="S")
    from core.cli.play import add_realtime_arg

    add_realtime_arg(p)
    p.set_defaults(func=run)


def envelope_problem(spec: str) -> str | None:
    """Why an ``--envelope`` value is unusable (one line naming the option and its range), or None.

    Checked when the command line is parsed: no library, sink or sound is opened for a show that would fail.
    """
    joint, *opts = spec.split(",")
    if not joint.strip():
        return f"--envelope {spec!r}: give a JOINT first"
    for opt in opts:
        key, eq, text = (part.strip() for part in opt.partition("="))
        if not eq or key not in ENVELOPE_OPTIONS:
            return f"--envelope {spec!r}: option {opt!r} is not one of {', '.join(ENVELOPE_OPTIONS)}=NUMBER"
        try:
            value = float(text)
        except ValueError:
            return f"--envelope {spec!r}: {key} must be a number, got {text!r}"
        _, low, high = ENVELOPE_OPTIONS[key]
        if not low <= value <= high:         # also refuses NaN and inf
            return f"--envelope {spec!r}: {key} must be between {low:g} and {high:g}, got {value:g}"
    return None      # min <= max is checked by EnvelopeMapping (it knows the defaults), before the show starts


class EnvelopeSpec(argparse.Action):
    """``--envelope``: refused by argparse (exit 2) when :func:`envelope_problem` finds a problem."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, value: str,
                 option_string: str | None = None) -> None:
        problem = envelope_problem(value)
        if problem:
            parser.error(problem)
        setattr(namespace, self.dest, value)


def parse_envelope(spec: str):
    from core.sound.envelope import EnvelopeError, EnvelopeMapping

    joint, *opts = spec.split(",")
    keys = {k: field for k, (field, _, _) in ENVELOPE_OPTIONS.items()}
    kw = {}
    for opt in opts:
        k, eq, v = opt.partition("=")
        if not eq or k.strip() not in keys:
            raise EnvelopeError(f"--envelope {spec!r}: option {opt!r} is not one of {', '.join(keys)}=NUMBER")
        try:
            kw[keys[k.strip()]] = float(v)
        except ValueError:
            raise EnvelopeError(f"--envelope {spec!r}: {k} must be a number, got {v!r}") from None
    return EnvelopeMapping(joint.strip(), **kw)


def run(args: argparse.Namespace) -> int:
    if args.list_devices:
        from core.sound.outputs import list_devices

        devices = list_devices()
        if not devices:
            print("no sound output devices (PortAudio lists none): use --audio wav:FILE")
        for d in devices:
            print(f"{d['index']:3d}{' *' if d['default'] else '  '} {d['name']} ({d['hostapi']}, "
                  f"{d['channels']} ch, {d['default_samplerate']:g} Hz)")
        return 0
    if not args.target:
        raise UPGError("give LIB::NAME (or --list-devices)")
    _check_edit_flags(args)
    from core.io.library import parse_spec
    from core.io.library.lock import library_lock
    from core.io.library.library import Library

    path, name = parse_spec(args.target)
    if args.set_sound or args.remove_sound or args.define:
        with library_lock(path, on_wait=lambda m: print(f"waiting: {m}", file=sys.stderr)):
            lib = Library.open_or_create(path) if args.define is None else Library.load(path)
            if args.set_sound or args.remove_sound:
                from core.sound.soundtrack import Soundtrack

                sound = Soundtrack.from_file(args.set_sound) if args.set_sound else None   # checked first
                if sound is None and name not in lib.sounds:
                    lib.get(name)           # an unknown motion is still said as such
                    print(f"{name!r} has no soundtrack: nothing to remove ({path} unchanged)")
                    return 0
                lib.set_sound(name, sound)
                what = f"soundtrack {sound!r}" if sound else "no soundtrack"
            else:
                from core.sound.shows import Show, ShowItem, parse_say

                for m in args.define:
                    lib.get(m)
                items = [ShowItem(m) for m in args.define]
                for spec in args.say:
                    n, _, rest = spec.partition(":")
                    if not n.isdigit() or not 1 <= int(n) <= len(items):
                        raise UPGError(f"--say {spec!r}: N must be an item number 1-{len(items)}")
                    items[int(n) - 1].say.append(parse_say(rest))
                lib.shows[name] = Show(name, items)
                lib.mark_dirty()
                what = f"show of {len(items)} motion(s)"
            lib.save()
        print(f"{name!r}: {what} ({path} saved)")
        return 0
    return _play(args, Library.load(path), name)


def _check_edit_flags(args: argparse.Namespace) -> None:
    """Refuse flag combinations of which one part would be ignored without a word.

    An edit (``--set-sound``, ``--remove-sound``, ``--define``) saves the library and exits: it does one thing,
    and a ``--sink`` beside it would not play.
    """
    edits = [flag for flag, on in (("--set-sound", args.set_sound), ("--remove-sound", args.remove_sound),
                                   ("--define", args.define)) if on]
    if len(edits) > 1:
        raise UPGError(f"{' and '.join(edits)} cannot be combined: run one edit at a time")
    if args.say and not args.define:
        raise UPGError("--say belongs to --define (it stores speech in a show's item): "
                       "--define MOTION [MOTION ...] --say N:AT:TEXT")
    if edits and args.sink:
        raise UPGError(f"{edits[0]} edits the library and exits; run the show again without it to play (--sink)")


def _play(args, lib, name: str) -> int:
    from core.cli._engine_run import await_engine, drive_engine, print_summary
    from core.cli.play import build_sink, describe_realtime
    from core.playback.engine import PlaybackEngine
    from core.robot import load_profile
    from core.sound.outputs import build_output
    from core.sound.show_runner import prepare_show, run_show
    from core.sound.shows import Show, ShowItem

    if not args.sink:
        raise UPGError("--sink is required to play (mujoco, dynamixel:PORT)")
    show = lib.shows.get(name) or (Show(name, [ShowItem(name)]) if name in lib else None)
    if show is None:
        raise UPGError(f"{lib.path}: no show or motion {name!r} (shows: {', '.join(lib.shows) or 'none'})")
    profile = load_profile(args.robot)
    envelopes = [parse_envelope(args.envelope)] if args.envelope else None
    for mapping in envelopes or []:   # checked here: inside the show it would only stop the show, after it began
        if mapping.joint not in profile.joint_names:
            raise UPGError(f"--envelope {args.envelope!r}: {mapping.joint!r} is not a joint of robot "
                           f"{profile.name!r} (joints: {', '.join(profile.joint_names)})")
    output = build_output(args.audio)
    with tempfile.TemporaryDirectory(prefix="upg-show-") as tmp:
        items = prepare_show(lib, show, Path(tmp))
        sinks = [build_sink(s, profile) for s in args.sink]
        engine = PlaybackEngine(profile, sinks, rate_hz=args.rate, estop_category=args.estop_category,
                                realtime=args.realtime)
        engine.start()
        voice = None
        done = threading.Event()

        def warn(text: str) -> None:
            print(f"warning: {text}", file=sys.stderr, flush=True)

        def sequence() -> None:
            try:
                for i, item_name in run_show(engine, items, output, on_warning=warn, envelope_mappings=envelopes,
                                             cancelled=done.is_set):
                    print(f"item {i + 1}/{len(items)}: {item_name}", flush=True)
            except Exception as exc:  # noqa: BLE001 - reported; the engine's stop paths stay
                warn(f"the show stopped: {exc}")
            finally:
                done.set()

        try:
            watch = None
            if args.voice_input:
                # A motion started by voice would cut the show's item and its sound: only 'stop' acts meanwhile.
                voice = _start_voice(args, engine, lib, busy=lambda: None if done.is_set() else
                                     "a show is playing (a voice command would cut it; the stop word stops it)")
                watch = VoiceWatch(voice.input)
            print(f"show {name!r}: {len(items)} item(s), about {sum(i.expected_s for i in items):.1f} s, on "
                  f"{', '.join(s.name for s in sinks)}, sound on {output.name if output else 'none'} "
                  f"(Ctrl-C: emergency stop)", flush=True)
            print(f"  real-time scheduling: {describe_realtime(engine)}", flush=True)
            runner = threading.Thread(target=sequence, name="show", daemon=True)
            runner.start()
            total = sum(i.expected_s for i in items) + 2.0
            result = drive_engine(engine, total, args.status_every, lambda st: st.summary(),
                                  before_rest=done.set, poll=watch)
        except BaseException:
            done.set()
            engine.shutdown()
            raise
        finally:
            if voice is not None:
                voice.close()
            if output is not None:
                output.close()
        print_summary(engine, result.state)
        _report_written(output)
        return result.exit_code()


def _report_written(output) -> None:
    """Where a WAV output put the sound: one file per sound started (FILE, then FILE.2.wav ...)."""
    written = getattr(output, "written", None)
    if written:
        print(f"  sound written to {', '.join(str(p) for p in written)}"
              + (" (one file per item with sound, in order)" if len(written) > 1 else ""), flush=True)
    elif written is not None:
        print("  sound: no item had a sound, no WAV written", flush=True)
    if getattr(output, "error", None):
        print(f"warning: sound output: {output.error}", file=sys.stderr, flush=True)


class VoiceWatch:
    """Says once when the voice input stops being heard: it ended, failed, or sent no audio for ``stall_s``.

    The voice is an extra stop, never the only one; but an operator who counts on it must know
    at once that it no longer listens (a phone's stream that dropped left the show playing on,
    with no word). Used as ``drive_engine``'s ``poll`` (it never ends the run).
    """

    def __init__(self, source, stall_s: float = 2.0, clock=time.monotonic) -> None:
        self.source, self.stall_s, self.clock = source, float(stall_s), clock
        self.blocks, self.last = source.blocks, clock()
        self.said = False

    def __call__(self, _state=None) -> bool:
        now = self.clock()
        if self.source.blocks != self.blocks:
            self.blocks, self.last = self.source.blocks, now
        if self.said:
            return False
        why = None
        if self.source.error:
            why = self.source.error
        elif not self.source.running:
            why = "it ended"
        elif now - self.last > self.stall_s:
            why = f"no audio for {self.stall_s:g} s"
        if why:
            self.said = True
            print(f"warning: the voice input {self.source.name} is no longer heard ({why}): the voice stop "
                  "does not listen any more; Ctrl-C and `python -m core estop` still stop", file=sys.stderr,
                  flush=True)
        return False


def _start_voice(args, engine, lib, busy=None):
    from core.sound.inputs import open_audio_input
    from core.sound.sync import play_with_sound
    from core.sound.voice import VoiceCommands

    try:
        src = open_audio_input(args.voice_input)
    except UPGError as exc:
        raise UPGError(f"--voice-input: {exc}") from None
    motions = {m.name: m for m in lib if m.model is not None and all(w.isalpha() for w in m.name.split())}
    for m in lib:
        if m.model is not None and m.name not in motions:
            print(f"  note: motion {m.name!r} is not a voice command: only names of letters can be spoken", flush=True)
    thresholds = {args.stop_word: args.stop_threshold} if args.stop_threshold is not None else None
    def said(event) -> None:    # the operator sees every command the voice gave, and every refusal
        what = {"estop": "emergency stop", "play": f"playing {event.keyword!r}"}.get(event.action,
                                                                                 f"refused ({event.why})")
        print(f"voice: {event.keyword!r} -> {what}", flush=True)

    voice = VoiceCommands(engine, motions, src.samplerate, stop_words=(args.stop_word,), thresholds=thresholds,
                          on_event=said,
                          # A motion called by voice plays without its sound (the show's output stays the
                          # show's): said once below, not warned about at each call.
                          play=lambda n, m: play_with_sound(engine, m.played_model(), None, None, loop=False, name=n,
                                                            warn_silent=False), busy=busy)
    for name, why in voice.skipped.items():
        print(f"  note: motion {name!r} is not a voice command: {why}; rename it to call it by voice", flush=True)
        motions.pop(name, None)
    src.add_listener(voice.listener)
    src.start()
    voice.input = src
    print(f"  voice commands on {src.name}: '{args.stop_word}' latches the emergency stop; "
          f"{', '.join(repr(n) for n in motions) or 'no motion names'} start motions while armed "
          f"(without their soundtracks)", flush=True)
    return voice

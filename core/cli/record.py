"""``python -m core record --source URL --seconds S -o OUT``: record a live source into a motion.

OUT is a skeleton CSV (``.csv``), MSR text (``.txt``, Kinect v1 sources) or
``LIB::NAME`` (a motion in library LIB, created if missing, with its human
angles). Lost tracking stays in the recording as invalid frames and is
listed in the clip's ``meta["lost_spans"]``.

``--audio-input mic|mic:DEVICE|file:PATH|http://PHONE:PORT/audio.wav`` records
the sound beside the skeleton, aligned to it on the host clock
(:mod:`core.sound.take_audio`): the library motion's soundtrack, or ``OUT.wav``
next to a file.
"""

from __future__ import annotations

import argparse
import time

from core.errors import UPGError
from core.sources.base import SourceError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("record", help="record a live skeleton source to a file or a library",
                              description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("--source", default="demo://", metavar="URL",
                   help="demo:// (default), file://PATH[?loop=1&rate=1], udp://HOST:PORT, "
                        "osc://HOST:PORT[?format=osceleton|nimate|dpkinect], camera://INDEX?model=PATH")
    p.add_argument("--seconds", type=float, required=True, help="how long to record (a play-once file may end sooner)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="OUT.csv, OUT.txt (MSR) or LIB::NAME")
    p.add_argument("--audio-input", default=None, metavar="SRC",
                   help="also record sound: mic, mic:DEVICE, file:PATH or http://PHONE:PORT/audio.wav (a phone "
                        "head's WAV stream); stored as the motion's soundtrack (LIB::NAME) or as OUT.wav")
    p.add_argument("--autosave-dir", default=None, metavar="DIR",
                   help="keep a crash-safe copy in DIR while recording (removed once saved)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from core.sources.recorder import Recorder
    from core.sources.registry import open_source

    if not args.seconds > 0:
        raise SourceError("--seconds must be positive")
    check_output(args.output)       # before the performer performs, not after
    from core.optim.data import MAX_LEARN_SECONDS

    if args.seconds > MAX_LEARN_SECONDS:
        print(f"note: a take of more than {MAX_LEARN_SECONDS:.0f} s is recorded but cannot be learned as one "
              "motion (train refuses it); record each motion as its own take", flush=True)
    audio = take = None
    if args.audio_input:
        from core.sound.inputs import open_audio_input
        from core.sound.take_audio import AudioTake

        audio = open_audio_input(args.audio_input)       # a bad input fails before anything is recorded
        take = AudioTake(audio.samplerate)
        audio.add_listener(take.listener)
    source = open_source(args.source)
    name = args.output.rpartition("::")[2] if "::" in args.output else "recording"
    recorder = Recorder(source, autosave_dir=args.autosave_dir, name=name)
    sound = None
    try:
        if audio is not None:
            audio.start()
        recorder.start()
        print(f"recording {args.source}{' and ' + audio.name if audio is not None else ''} for "
              f"{args.seconds:g} s ...", flush=True)
        end = time.monotonic() + args.seconds
        while time.monotonic() < end and not recorder.wait_finished(min(0.1, max(0.0, end - time.monotonic()))):
            pass
        clip = recorder.stop()
        if audio is not None:
            from core.sound.take_audio import AUDIO_LINGER_S

            time.sleep(AUDIO_LINGER_S)
            audio.stop()
            audio.join()
            if audio.error:
                print(f"warning: the audio input failed ({audio.error}); the take is kept without sound", flush=True)
            else:
                sound = take.finish(recorder.t0, clip.duration + 1.0 / max(clip.frame_rate, 1.0))
    finally:
        source.close()
        if audio is not None:
            audio.stop()
    source.raise_if_failed()
    try:
        where = _save(clip, args.output, sound)
    except (UPGError, OSError) as exc:
        # The take is never lost: it goes to a skeleton CSV beside the target (else here, else /tmp).
        kept = rescue_take(clip, args.output, name)
        lib = _target_file(args.output) if "::" in args.output else "LIB"
        raise UPGError(f"{exc}\n  the take was kept in {kept} (add it with: python -m core library {lib} add "
                       f"{kept})" if kept else f"{exc}\n  and the take could not be kept anywhere") from None
    finally:
        if take is not None:
            take.close()
    recorder.discard_autosave()
    spans = clip.meta["lost_spans"]
    print(f"{clip.n_frames} frames, {clip.duration:.2f} s, {len(clip.meta['lost_frames'])} lost in "
          f"{len(spans)} span(s); {source.stats().summary()} -> {where}")
    return 0


def _target_file(output: str):
    """The file ``-o`` writes: LIB of ``LIB::NAME``, else the path itself."""
    from pathlib import Path

    from core.io.library.transfer import is_library_spec, parse_spec

    return parse_spec(output)[0] if is_library_spec(output) else Path(output)


def check_output(output: str) -> None:
    """Refuse an output the take could not be saved to (unknown kind, missing or read-only folder)."""
    from core.io.atomic import output_folder_problem
    from core.io.library.transfer import is_library_spec
    from core.sources.recorder import RecordError

    target = _target_file(output)
    if not is_library_spec(output) and target.suffix.lower() not in (".csv", ".txt"):
        raise RecordError(f"{output}: write .csv (skeleton CSV), .txt (MSR text, Kinect v1 sources) or LIB::NAME"
                          + (" (BVH needs joint rotations, which live frames do not carry)"
                             if target.suffix.lower() == ".bvh" else ""))
    problem = output_folder_problem(target)
    if problem:
        raise RecordError(f"{output}: {problem}")
    if target.exists() and not target.is_file():
        raise RecordError(f"{output}: {str(target)!r} is not a file")


def rescue_take(clip, output: str, name: str) -> str | None:
    """Write the take as a skeleton CSV where it can go: beside the target, else here, else the temp folder."""
    import tempfile
    from pathlib import Path

    from core.io.skeleton_csv import write_skeleton_csv

    target = _target_file(output)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name) or "recording"
    for folder in (target.expanduser().parent, Path.cwd(), Path(tempfile.gettempdir())):
        path = folder / f"{safe}-unsaved-{stamp}.csv"
        try:
            write_skeleton_csv(clip, path)
            return str(path.resolve())
        except Exception:  # noqa: BLE001 - any reason this folder cannot take it: try the next
            continue
    return None


def _save(clip, output: str, sound=None) -> str:
    """Save the take; a ``LIB::NAME`` target is loaded, added to and saved under LIB's advisory lock."""
    from core.sources.recorder import save_recording

    if "::" not in output:
        return save_recording(clip, output, sound=sound)
    from core.cli.library import say_waiting
    from core.io.library.lock import library_lock
    from core.io.library.transfer import parse_spec

    with library_lock(parse_spec(output)[0], on_wait=say_waiting):
        return save_recording(clip, output, sound=sound)

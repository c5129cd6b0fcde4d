"""``python -m core record --source URL --seconds S -o OUT``: record a live source into a motion.

OUT is a skeleton CSV (``.csv``), MSR text (``.txt``, Kinect v1 sources) or
``LIB::NAME`` (a motion in library LIB, created if missing, with its human
angles). Lost tracking stays in the recording as invalid frames and is
listed in the clip's ``meta["lost_spans"]``.

``--audio-input mic|mic:DEVICE|file:PATH|http://PHONE:PORT/audio.wav`` records
the sound beside the skeleton, aligned to it on the host clock
(:mod:`core.sound.take_audio`): the library motion's soundtrack, or ``OUT.wav``
next to a file.

Ctrl-C (or SIGTERM, SIGHUP) ends the take early and saves it as a normal end
does (exit code 0; ``--seconds inf`` records until then). A second one during
the save abandons it (atomic: OUT is left as it was) for a rescue CSV, exit 130.
"""

from __future__ import annotations

import argparse
import sys
import time

from core.errors import UPGError
from core.sources.base import SourceError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("record", help="record a live skeleton source to a file or a library",
                              description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("--source", default="demo://", metavar="URL",
                   help="demo:// (default), file://PATH[?loop=1&rate=1], udp://HOST:PORT, "
                        "osc://HOST:PORT[?format=osceleton|nimate|dpkinect], camera://INDEX?model=PATH")
    p.add_argument("--seconds", type=float, required=True,
                   help="how long to record (a play-once file may end sooner; inf: until Ctrl-C); "
                        "Ctrl-C ends the take early and saves it")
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
    clip = sound = None
    try:
        clip, sound, stopped_by = _record(recorder, source, audio, take, args)
        where = _save_or_rescue(recorder, clip, args.output, name, sound)
    except KeyboardInterrupt as exc:
        # A second Ctrl-C (during the save), or one before recording began: keep what there is, then end.
        return _interrupted(recorder, clip, args.output, name, exc, sound=sound, take=take)
    finally:
        if take is not None:
            take.close()
    recorder.discard_autosave()
    spans = clip.meta["lost_spans"]
    ended = f" (ended early by {stopped_by})" if stopped_by else ""
    _say(f"{clip.n_frames} frames, {clip.duration:.2f} s{ended}, {len(clip.meta['lost_frames'])} lost in "
         f"{len(spans)} span(s); {source.stats().summary()} -> {where}")
    if source.error is not None:
        # Nothing is lost: the frames before the failure were saved above; the exit code says it ended badly.
        print(f"warning: the source failed during the take: {source.error}; the {clip.n_frames} frames "
              "recorded before it were saved", file=sys.stderr, flush=True)
        return 1
    # 0 after Ctrl-C too: ending a take with Ctrl-C (e.g. ``--seconds inf``) is a normal end, and it was saved.
    return 0


def _record(recorder, source, audio, take, args: argparse.Namespace) -> tuple:
    """Record until the time is up, a play-once source ends or a stop signal: ``(clip, sound, stopped_by)``."""
    sound = None
    try:
        if audio is not None:
            audio.start()
        recorder.start()
        print(f"recording {args.source}{' and ' + audio.name if audio is not None else ''} for "
              f"{args.seconds:g} s ...", flush=True)
        stopped_by = _wait_for_end(recorder, args.seconds)
        clip = recorder.stop()
        if audio is not None:
            sound = _finish_audio(audio, take, recorder, clip)
    finally:
        source.close()
        if audio is not None:
            audio.stop()
    if clip is None or clip.n_frames == 0:
        source.raise_if_failed()        # nothing to keep: the source's error is the answer
    return clip, sound, stopped_by       # a source that failed mid-take: what came before it is saved


def _wait_for_end(recorder, seconds: float) -> str | None:
    """Wait out ``seconds`` (or a play-once source's end); None, or what stopped the take early.

    Ctrl-C, SIGTERM and SIGHUP (``StopSignal``) end the take here so that it is
    saved as at a normal end: with ``--seconds inf`` they are the only way to end it.
    """
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and not recorder.wait_finished(min(0.1, max(0.0, end - time.monotonic()))):
            pass
    except KeyboardInterrupt as exc:
        reason = getattr(exc, "reason", "Ctrl-C")
        _say(f"{reason}: recording ended, saving the take (another Ctrl-C skips to a quick rescue copy)", err=True)
        return reason
    return None


def _finish_audio(audio, take, recorder, clip):
    """Stop the audio input after a short linger; the take's sound, or None if the input failed."""
    from core.sound.take_audio import AUDIO_LINGER_S

    time.sleep(AUDIO_LINGER_S)
    audio.stop()
    audio.join()
    if audio.error:
        _say(f"warning: the audio input failed ({audio.error}); the take is kept without sound")
        return None
    return take.finish(recorder.t0, clip.duration + 1.0 / max(clip.frame_rate, 1.0))


def _save_or_rescue(recorder, clip, output: str, name: str, sound) -> str:
    """Save the take where asked; if that fails, keep it in a rescue CSV and raise saying where."""
    try:
        return _save(clip, output, sound)
    except (UPGError, OSError) as exc:
        # The take is never lost: it goes to a skeleton CSV beside the target (else here, else /tmp).
        kept = rescue_take(clip, output, name)
        heard = rescue_sound(sound, kept)
        raise UPGError(f"{exc}\n  {_kept_note(recorder, output, kept, heard)}") from None


def _interrupted(recorder, clip, output: str, name: str, exc: KeyboardInterrupt, sound=None,
                 take=None) -> int:
    """A stop signal before the take was saved: write it to a rescue CSV (fast, atomic); exit code 130.

    The take's sound goes beside it as a WAV: ``sound`` if it was aligned already, else what ``take``
    collected, aligned now (a second Ctrl-C while the sound was being finished or the take saved lost it).
    """
    from core.sources.recorder import RecordError

    reason = getattr(exc, "reason", "Ctrl-C")
    if clip is None:
        try:
            clip = recorder.stop()      # idempotent: the frames received until now
        except RecordError:
            _say(f"interrupted ({reason}): nothing was recorded", err=True)
            return 130
    kept = rescue_take(clip, output, name)
    if sound is None and take is not None and kept:
        sound = _aligned_sound(take, recorder, clip)
    heard = rescue_sound(sound, kept)
    _say(f"interrupted ({reason}) before the take was saved to {output} (left as it was)\n  "
         f"{_kept_note(recorder, output, kept, heard)}", err=True)
    return 130


def _aligned_sound(take, recorder, clip):
    """What ``take`` heard, aligned to the clip; None if it heard nothing or cannot be read."""
    from core.sound.soundtrack import SoundError

    try:
        return take.finish(recorder.t0, clip.duration + 1.0 / max(clip.frame_rate, 1.0))
    except (SoundError, OSError, RuntimeError, TypeError):
        return None


def rescue_sound(sound, kept: str | None) -> str | None:
    """Write a take's sound beside its rescue CSV (same name, ``.wav``); its path, or None."""
    from pathlib import Path

    from core.io.atomic import atomic_write_bytes

    if sound is None or not kept:
        return None
    path = Path(kept).with_suffix(".wav")
    try:
        atomic_write_bytes(path, sound.data)
    except OSError:
        return None
    return str(path)


def _kept_note(recorder, output: str, kept: str | None, heard: str | None = None) -> str:
    """Where an unsaved take went, and how to add it (else where its autosave copy is)."""
    lib = _target_file(output) if "::" in output else "LIB"
    if kept and heard and "::" in output:
        name = output.rpartition("::")[2]
        return (f"the take was kept in {kept} and its sound in {heard} (add them with: python -m core "
                f"library {lib} add {kept} --name '{name}', then python -m core show {output!r} --set-sound "
                f"{heard})")
    if kept and heard:
        return f"the take was kept in {kept} and its sound in {heard}"
    if kept:
        return f"the take was kept in {kept} (add it with: python -m core library {lib} add {kept})"
    saver = recorder.autosaver
    if saver is not None:
        return (f"the take could not be written anywhere; its autosave copy is in {saver.session_dir} "
                f"(add it with: python -m core library {lib} recover {saver.session_dir.parent})")
    return "and the take could not be kept anywhere"


def _say(text: str, err: bool = False) -> None:
    """Print, ignoring a terminal that is gone (after SIGHUP): the take is saved all the same."""
    try:
        print(text, file=sys.stderr if err else sys.stdout, flush=True)
    except OSError:
        pass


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

"""``python -m core library LIB ACTION``: list, add, remove, rename, tag, export motions.

Every action that changes the library saves it atomically (the previous file
is kept as ``LIB.bak``); ``add`` and ``merge`` create LIB if it is missing.
Each such action holds the library's advisory lock (``LIB.lock``) from its
load to its save, so a concurrent ``train -o LIB::NAME`` or GUI save is not
lost; a busy lock is waited for (up to 30 s, with a message), then rc 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from core.errors import LibraryError
from core.io.library import (CLASH_POLICIES, Library, export_angles_csv, export_model_json, import_angles_csv,
                             import_model_json, import_recording, recover)
from core.io.library.codec import encode_joint_set
from core.io.library.lock import library_lock
from core.io.library.motion import Motion
from core.io.library.validate import check_model
from core.io.trajectory_csv import is_joint_angle_csv
from core.joint_roles import load_joint_map


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("library", help="manage a motion library file",
                              description=__doc__.splitlines()[0])
    p.add_argument("library", metavar="LIB", help="library file (e.g. show.upglib)")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True

    a = actions.add_parser("list", help="names, tags, frames and metrics of every motion")
    a.add_argument("--tag", help="only motions with this tag")
    a.set_defaults(func=_list)
    a = actions.add_parser("info", help="everything about one motion")
    a.add_argument("name")
    a.set_defaults(func=_info)
    a = actions.add_parser("add", help="import a recording (MSR, BVH, skeleton CSV), robot joint angles (.csv) "
                                       "or a model (.json); creates LIB")
    a.add_argument("file", type=Path)
    a.add_argument("--name", help="motion name (default: the file name)")
    a.add_argument("--no-angles", action="store_true", help="store the recording without human angles")
    a.add_argument("--tag", action="append", default=[], help="tag to give the motion (repeatable)")
    a.add_argument("--joint-map", metavar="FILE.toml", default=None,
                   help="BVH: which joint plays which role (as for `angles`; docs/formats.md)")
    a.add_argument("--up", choices=("auto", "y", "z"), default="auto", help="BVH: the file's up axis (default: detected)")
    a.add_argument("--robot", default="bioloid", metavar="bioloid|PATH",
                   help="a joint-angle CSV: the robot whose joints its columns are (default bioloid)")
    a.set_defaults(func=_add)
    a = actions.add_parser("remove", help="remove a motion")
    a.add_argument("name")
    a.set_defaults(func=_remove)
    a = actions.add_parser("rename", help="rename a motion")
    a.add_argument("old")
    a.add_argument("new")
    a.set_defaults(func=_rename)
    a = actions.add_parser("duplicate", help="copy a motion under a new name")
    a.add_argument("name")
    a.add_argument("new", nargs="?", help="name of the copy (default: 'NAME (2)')")
    a.set_defaults(func=_duplicate)
    a = actions.add_parser("tag", help="add tags to a motion")
    a.add_argument("name")
    a.add_argument("tags", nargs="+", metavar="TAG")
    a.set_defaults(func=_tag)
    a = actions.add_parser("untag", help="remove tags from a motion")
    a.add_argument("name")
    a.add_argument("tags", nargs="+", metavar="TAG")
    a.set_defaults(func=_untag)
    a = actions.add_parser("notes", help="set a motion's notes")
    a.add_argument("name")
    a.add_argument("text")
    a.set_defaults(func=_notes)
    a = actions.add_parser("export", help="write a motion's angles (.csv) or model (.json)")
    a.add_argument("name")
    a.add_argument("-o", "--output", required=True, type=Path, help="OUT.csv (angles) or OUT.json (model)")
    a.add_argument("--which", help="trajectory label for CSV (default robot: stored, else computed from the "
                                   "recording as train does; else human)")
    a.set_defaults(func=_export)
    a = actions.add_parser("merge", help="add every motion of another library")
    a.add_argument("other", type=Path)
    a.add_argument("--on-clash", choices=CLASH_POLICIES, default="rename",
                   help="name taken: rename to 'NAME (2)' (default), replace, skip, or error")
    a.set_defaults(func=_merge)
    a = actions.add_parser("recover", help="add recordings left unsaved in an autosave folder")
    a.add_argument("folder", type=Path)
    a.add_argument("--keep", action="store_true", help="leave the autosave files in place")
    a.set_defaults(func=_recover)
    a = actions.add_parser("check", help="load and validate the file (exit 2 if damaged)")
    a.set_defaults(func=_check)


def _load(args) -> Library:
    path = Path(args.library)
    if not path.exists():
        raise LibraryError(f"{path}: no such library")
    return Library.load(path)


def say_waiting(message: str) -> None:
    """Tell the user a library is locked by another program (printed once per wait)."""
    print(f"waiting: {message}", file=sys.stderr, flush=True)


@contextmanager
def _editing(args, create: bool = False) -> Iterator[Library]:
    """The library, loaded (or created) and saved under its lock: nobody saves in between."""
    with library_lock(args.library, on_wait=say_waiting):
        yield Library.open_or_create(args.library) if create else _load(args)


def _contents(m: Motion) -> str:
    parts = []
    if m.recording is not None:
        parts.append("recording")
    parts.extend(f"{label} angles" for label in m.trajectories)
    if m.model is not None:
        parts.append("model")
    return ", ".join(parts) or "empty"


def _metrics_text(m: Motion) -> str:
    return " ".join(f"{k}={'-' if v is None else f'{v:.4g}'}" for k, v in m.metrics.items())


def _list(args) -> int:
    lib = _load(args)
    motions = lib.find(args.tag) if args.tag else list(lib)
    if not motions:
        print(f"{args.library}: no motions" + (f" tagged {args.tag!r}" if args.tag else ""))
        return 0
    width = max(len(m.name) for m in motions)
    print(f"{'NAME':<{width}}  {'FRAMES':>6}  {'SECONDS':>7}  TAGS / CONTENTS / METRICS")
    for m in motions:
        tags = ",".join(m.tags) or "-"
        line = f"{m.name:<{width}}  {m.n_frames:>6}  {m.duration:>7.2f}  [{tags}]  {_contents(m)}"
        metrics = _metrics_text(m)
        print(line + (f"  {metrics}" if metrics else ""))
    print(f"{len(motions)} motion(s)")
    return 0


def _info(args) -> int:
    m = _load(args).get(args.name)
    print(f"name:       {m.name}")
    print(f"tags:       {', '.join(m.tags) or '-'}")
    print(f"notes:      {m.notes or '-'}")
    print(f"created:    {m.created}")
    print(f"modified:   {m.modified}")
    print(f"robot:      {m.robot_profile or '-'}")
    print(f"optimiser:  {m.optimiser or '-'}" + (f" {json.dumps(m.optimiser_settings)}" if m.optimiser_settings else ""))
    print(f"seed:       {'-' if m.seed is None else m.seed}")
    print(f"metrics:    {_metrics_text(m) or '-'}")
    if m.recording is not None:
        c = m.recording
        print(f"recording:  {c.n_frames} frames, {c.duration:.2f} s, {c.frame_rate:.1f} fps, "
              f"joint set {encode_joint_set(c.joint_set)['name']} ({c.joint_set.n_joints} joints), "
              f"{int(c.lost_frames.sum())} lost frames, source {c.source or '-'}")
    for label, t in m.trajectories.items():
        print(f"angles:     {label}: {t.n_frames} frames, {len(t.joints)} joints ({', '.join(t.joints)}), "
              f"{int((~t.valid).sum())} invalid, {int(t.repaired.sum())} repaired values")
    if m.model is not None:
        md = m.model
        n_osc = sum(j.rhythmic.n_oscillators for j in md.joints)
        print(f"model:      {len(md.joints)} joints, {n_osc} oscillators, omega {md.omega:.4g} rad/s, "
              f"duration {md.duration:.2f} s, dt {md.dt:g} s")
        from core.upg.sections import describe_sections

        print(f"sections:   {describe_sections(md)}")
    return 0


def _save(lib: Library, message: str) -> int:
    path = lib.save()
    print(f"{message} ({path} saved)")
    return 0


def _add(args) -> int:
    # The file is read and its angles computed before the lock is taken (they take a while).
    scratch = Library()
    angles_csv = is_joint_angle_csv(args.file)
    if (args.file.suffix.lower() == ".json" or angles_csv) and (args.joint_map or args.up != "auto"):
        raise LibraryError(f"{args.file}: --joint-map and --up apply to BVH recordings")
    if args.file.suffix.lower() == ".json":
        motion = import_model_json(scratch, args.file, name=args.name)
        check_model(motion.model, str(args.file))    # refused before LIB is touched, as a load would refuse it
    elif angles_csv:
        from core.robot import load_profile

        motion = import_angles_csv(scratch, args.file, load_profile(args.robot), name=args.name)
    else:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            joint_map = load_joint_map(args.joint_map) if args.joint_map else None
            motion = import_recording(scratch, args.file, name=args.name, angles=not args.no_angles,
                                      joint_map=joint_map, up=args.up)
        for w in caught:
            print(f"warning: {w.message}")
    with _editing(args, create=True) as lib:
        lib.add(motion, on_clash="rename")
        if args.tag:
            lib.tag(motion.name, *args.tag)
        return _save(lib, f"added {motion.name!r}: {_contents(motion)}, {motion.n_frames} frames")


def _remove(args) -> int:
    with _editing(args) as lib:
        lib.remove(args.name)
        return _save(lib, f"removed {args.name!r}")


def _rename(args) -> int:
    with _editing(args) as lib:
        lib.rename(args.old, args.new)
        return _save(lib, f"renamed {args.old!r} to {args.new!r}")


def _duplicate(args) -> int:
    with _editing(args) as lib:
        new = lib.duplicate(args.name, args.new)
        return _save(lib, f"copied {args.name!r} to {new!r}")


def _tag(args) -> int:
    with _editing(args) as lib:
        before = list(lib.get(args.name).tags)
        lib.tag(args.name, *args.tags)
        tags = lib.get(args.name).tags
        if tags == before:      # nothing to write: LIB and its .bak stay as they are
            print(f"{args.name!r} already has tag(s) {', '.join(dict.fromkeys(args.tags))}; tags: {', '.join(tags)}")
            return 0
        return _save(lib, f"{args.name!r} tags: {', '.join(tags)}")


def _untag(args) -> int:
    with _editing(args) as lib:
        _require_tags(lib.get(args.name), args.tags)
        lib.untag(args.name, *args.tags)
        return _save(lib, f"{args.name!r} tags: {', '.join(lib.get(args.name).tags) or '-'}")


def _require_tags(motion: Motion, tags: list[str]) -> None:
    """Refuse an untag naming a tag the motion lacks (a typo): nothing is saved, LIB and LIB.bak stay as they are."""
    absent = [t for t in dict.fromkeys(tags) if t not in motion.tags]
    if absent:
        raise LibraryError(f"motion {motion.name!r} has no tag {', '.join(map(repr, absent))} (its tags: "
                           f"{', '.join(motion.tags) or 'none'}); nothing removed")


def _notes(args) -> int:
    with _editing(args) as lib:
        lib.set_notes(args.name, args.text)
        return _save(lib, f"{args.name!r} notes set")


def _export(args) -> int:
    motion = _load(args).get(args.name)
    suffix = args.output.suffix.lower()
    if suffix == ".csv":
        label = export_angles_csv(motion, args.output, which=args.which)
        print(f"wrote {label} angles of {motion.name!r} to {args.output}")
    elif suffix == ".json":
        export_model_json(motion, args.output)
        print(f"wrote model of {motion.name!r} to {args.output}")
    else:
        raise LibraryError(f"{args.output}: export to .csv (angles) or .json (model), not {suffix or 'no extension'!r}")
    return 0


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (the same resolved path, or a hard or symbolic link to it)."""
    if a.resolve() == b.resolve():
        return True
    try:
        return a.samefile(b)
    except OSError:           # either is missing: not the same existing file
        return False


def _merge(args) -> int:
    if _same_file(Path(args.library), args.other):
        # Merging a library into itself would copy every motion as 'NAME (2)'.
        raise LibraryError(f"{args.other}: cannot merge a library into itself ({args.library} is the same file); "
                           "use 'duplicate NAME' to copy one motion")
    other = Library.load(args.other)
    with _editing(args, create=True) as lib:
        shows_before = dict(lib.shows)
        names = lib.merge(other, on_clash=args.on_clash)
        if other.gestures:
            print(f"note: the gesture vocabulary of {args.other} is not merged ({len(other.gestures.classes)} "
                  "gesture(s)); teach them here, or keep that library for the game", flush=True)
        shows = [n for n, s in lib.shows.items() if shows_before.get(n) is not s]
        return _save(lib, f"merged {len(names)} motion(s)" + (f" and {len(shows)} show(s)" if other.shows else "")
                     + f" from {args.other}")


def _check_folder(folder: Path) -> None:
    """Refuse a missing or non-folder AUTOSAVE_DIR: recover() reads either as 'nothing to recover' (a typo)."""
    if not folder.exists():
        raise LibraryError(f"{folder}: no such folder (recover reads an autosave folder)")
    if not folder.is_dir():
        raise LibraryError(f"{folder}: not a folder (recover reads an autosave folder, not a file)")


def _recover(args) -> int:
    _check_folder(args.folder)
    found = recover(args.folder)
    if not found:
        print(f"{args.folder}: no unsaved recordings")
        return 0
    with _editing(args, create=True) as lib:
        added = []
        for rec in found:
            for problem in rec.problems:
                print(f"warning: {problem}")
            if rec.clip.n_frames == 0:
                continue
            added.append(lib.add(Motion(name=rec.name, recording=rec.clip, notes=f"recovered from autosave "
                                                                                 f"(started {rec.started})"),
                                 on_clash="rename"))
        code = _save(lib, f"recovered {len(added)} recording(s): {', '.join(added) or '-'}")
    if not args.keep:
        for rec in found:
            rec.discard()
    return code


def _check(args) -> int:
    lib = _load(args)
    print(f"{args.library}: OK, {len(lib)} motion(s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run this command alone: ``python -m core.cli.library LIB ACTION ...``.

    Same parser, actions and exit codes as ``python -m core library``, without
    importing every other command (scripts calling the library in a loop
    start faster).
    """
    import sys

    from core.cli import _run     # the package's own error reporting (the package is imported already)

    parser = argparse.ArgumentParser(prog="python -m core")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["library", *(sys.argv[1:] if argv is None else argv)])
    return _run(args)


if __name__ == "__main__":
    raise SystemExit(main())

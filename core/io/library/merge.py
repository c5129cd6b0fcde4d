"""Three-way merge of library versions, so a save never drops another program's update.

The GUI keeps a library open for minutes; meanwhile ``python -m core train
... -o LIB::NAME`` may add or retrain a motion in the same file. When the
GUI then saves, :meth:`Library.save` (with ``on_disk_change="merge"``) merges
per motion name, comparing each version with the *base* (the file as this
program last loaded or saved it):

==================  ==================  ===========================================
here                on disk             result
==================  ==================  ===========================================
unchanged           changed / added     the disk's version
changed / added     unchanged           ours
changed             changed (differs)   ours, and the disk's as ``NAME (on disk)``
unchanged           removed             removed
changed             removed             ours (kept: it holds new work)
removed             unchanged           removed
removed             changed             the disk's version (kept: new work)
==================  ==================  ===========================================

So nothing either side did is lost: at worst a motion both sides changed is
there twice. Motions are compared by a fingerprint of their stored form
(metadata and array bytes), so a motion only loaded and saved again counts as
unchanged.
"""

from __future__ import annotations

import hashlib
import json
from typing import Iterable

from core.io.library.codec import encode_motion
from core.io.library.format import array_to_npy
from core.io.library.motion import Motion

#: Suffix of the disk's copy of a motion changed on both sides.
CONFLICT_SUFFIX = " (on disk)"


def motion_fingerprint(motion: Motion) -> str:
    """SHA-256 over a motion's stored form: its document entry and its arrays' .npy bytes."""
    arrays: dict = {}
    entry = encode_motion(motion, "m", arrays)
    digest = hashlib.sha256(json.dumps(entry, sort_keys=True, ensure_ascii=False, allow_nan=True).encode("utf-8"))
    for member in sorted(arrays):
        digest.update(member.encode("utf-8"))
        digest.update(array_to_npy(arrays[member]))
    return digest.hexdigest()


def _prints(motions: Iterable[Motion]) -> dict[str, str]:
    return {m.name: motion_fingerprint(m) for m in motions}


def merge_versions(base: list[Motion], ours: list[Motion], theirs: list[Motion]) -> tuple[list[Motion], list[str]]:
    """Merge our motions with the disk's, both descended from ``base`` (see the module docstring).

    Parameters
    ----------
    base, ours, theirs : list of Motion
        The last version this program read or wrote, its version now, the file's version now.

    Returns
    -------
    (list of Motion, list of str)
        The merged motions (ours in our order, then the disk's new ones in
        its order) and one line per motion taken from or decided by the
        disk's version, for the user.
    """
    fb, fo, ft = _prints(base), _prints(ours), _prints(theirs)
    by_theirs = {m.name: m for m in theirs}
    merged: list[Motion] = []
    placed: set[int] = set()  # ids of the disk's motions already merged
    notes: list[str] = []
    for motion in ours:
        name = motion.name
        if name not in ft:
            if name in fb and fo[name] == fb[name]:
                notes.append(f"{name!r} was removed by another program")
                continue
            merged.append(motion)  # added here, or changed here and removed there: new work is kept
        elif fo[name] == ft[name] or ft[name] == fb.get(name):
            merged.append(motion)
        elif fo[name] == fb.get(name):
            merged.append(by_theirs[name])
            placed.add(id(by_theirs[name]))
            notes.append(f"{name!r} was changed by another program: its version kept")
        else:
            merged.append(motion)
            twin = by_theirs[name]
            taken = {m.name for m in ours} | set(ft)
            twin.name = _free_name(name + CONFLICT_SUFFIX, taken)
            merged.append(twin)
            placed.add(id(twin))
            notes.append(f"{name!r} was changed here and by another program: theirs kept as {twin.name!r}")
    ours_names = set(fo)
    for motion in theirs:
        name = motion.name
        if name in ours_names or id(motion) in placed:
            continue
        if name in fb and ft[name] == fb[name]:
            continue  # removed here, unchanged there
        merged.append(motion)
        notes.append(f"{name!r} was {'changed' if name in fb else 'added'} by another program: kept")
    return merged, notes


def _free_name(name: str, taken: set[str]) -> str:
    if name not in taken:
        return name
    k = 2
    while f"{name} {k}" in taken:
        k += 1
    return f"{name} {k}"

"""The motion library: an ordered set of uniquely named motions, saved safely.

``Library.load(path)`` returns a new object or raises :class:`LibraryError`, so
a caller's current library is only replaced when a load fully succeeds.
``save()`` checks that the bytes it is about to write load back, then writes
them atomically (temporary file, fsync, rename), keeping the previous file as
``LIB.bak``, while holding the file's advisory lock (:mod:`.lock`). With
``on_disk_change="merge"`` a save first merges what another program saved
since this library was loaded (:mod:`.merge`) instead of overwriting it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from core.errors import LibraryError
from core.io.atomic import atomic_write_bytes, remove_stale_temporaries
from core.io.library import format as fmt
from core.io.library.codec import encode_library
from core.io.library.lock import DEFAULT_TIMEOUT_S, library_lock
from core.io.library.migrate import migrate
from core.io.library.motion import Motion, name_problem, now_iso
from core.io.library.validate import decode_library

#: How name clashes are resolved by :meth:`Library.add` and :meth:`Library.merge`.
CLASH_POLICIES = ("error", "rename", "replace", "skip")
#: What :meth:`Library.save` does when the file changed on disk since this library read or wrote it.
DISK_CHANGE_POLICIES = ("overwrite", "merge")
# "gestures" (optional) is the gesture vocabulary of the puppetry game (core/game/vocabulary.py).
# "sounds": optional soundtracks of motions (core.sound.library_sounds), same schema version.
# "shows": optional shows of motions (core.sound.shows), same schema version.
_TOP_KEYS = {"format", "schema_version", "motions", "arrays", "gestures", "sounds", "shows"}


def decode_bytes(source: str | Path | bytes, label: str | None = None) -> list[Motion]:
    """Read, migrate and validate a library file (or its bytes) into motions.

    Raises
    ------
    LibraryError
        Anything wrong with the file; the message names file, motion and field.
    """
    label = label or (str(source) if not isinstance(source, (bytes, bytearray)) else "<bytes>")
    return _decode_full(source, label)[0]


def _decode_document(doc: dict, members: dict, label: str):
    """Motions and gesture vocabulary of a migrated document (``LibraryError`` if anything is wrong)."""
    return _decode_all_parts(doc, members, label)[:2]


def _decode_all_parts(doc: dict, members: dict, label: str):
    """(motions, gesture vocabulary, soundtracks, shows) of a migrated document."""
    from core.game.vocabulary import GestureVocabulary, decode_vocabulary
    from core.sound.library_sounds import decode_sounds, split_members
    from core.sound.shows import decode_shows

    members, sound_members = split_members(members)
    arrays = fmt.decode_arrays(doc.get("arrays"), members, label)
    vocabulary, used = GestureVocabulary(), set()
    if "gestures" in doc:
        vocabulary, used = decode_vocabulary(doc["gestures"], arrays, label)
    motions = decode_library(doc, {k: v for k, v in arrays.items() if k not in used}, label)
    names = [m.name for m in motions]
    sounds = decode_sounds(doc.get("sounds"), sound_members, names, label)
    return motions, vocabulary, sounds, decode_shows(doc.get("shows"), names, label)


def _decode_full(source: str | Path | bytes, label: str):
    """(motions, gesture vocabulary) of a library file or its bytes."""
    return decode_all(source, label)[:2]


def decode_parts(source: str | Path | bytes, label: str | None = None) -> tuple[list[Motion], dict]:
    """:func:`decode_bytes`, plus the soundtracks (motion name -> ``Soundtrack``)."""
    parts = decode_all(source, label)
    return parts[0], parts[2]


def decode_all(source: str | Path | bytes, label: str | None = None):
    """(motions, gesture vocabulary, soundtracks, shows) of a library file or its bytes."""
    label = label or (str(source) if not isinstance(source, (bytes, bytearray)) else "<bytes>")
    members = fmt.read_members(source, label)
    doc = fmt.parse_document(members, label)
    if doc.get("format") != fmt.FORMAT_ID:
        raise LibraryError(f"{label}: not a motion library (field 'format' is {doc.get('format')!r}, "
                           f"expected {fmt.FORMAT_ID!r})")
    doc, members = migrate(doc, members, label)
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise LibraryError(f"{label}: document: unknown field {unknown[0]!r}")
    return _decode_all_parts(doc, members, label)


def unique_name(base: str, taken) -> str:
    """``base`` if free, else ``"base (2)"``, ``"base (3)"`` ... (the first free one)."""
    if base not in taken:
        return base
    k = 2
    while f"{base} ({k})" in taken:
        k += 1
    return f"{base} ({k})"


class Library:
    """Named motions in insertion order.

    Parameters
    ----------
    motions : iterable of Motion
        Initial content (names must be unique).
    path : Path, optional
        File the library was loaded from / is saved to.

    Attributes
    ----------
    dirty : bool
        True when there are changes not yet saved. Operations of this class set
        it; code that changes a :class:`Motion` in place calls :meth:`mark_dirty`.
    """

    def __init__(self, motions=(), path: str | Path | None = None, gestures=None):
        from core.game.vocabulary import GestureVocabulary

        self._motions: list[Motion] = []
        #: The gesture vocabulary (core.game.vocabulary); change it in place, then call mark_dirty().
        self.gestures = gestures if gestures is not None else GestureVocabulary()
        #: Soundtracks: motion name -> ``core.sound.soundtrack.Soundtrack`` (see :meth:`set_sound`).
        self.sounds: dict = {}
        #: Shows: name -> ``core.sound.shows.Show`` (ordered motions with say events).
        self.shows: dict = {}
        self.path = Path(path) if path is not None else None
        for motion in motions:
            self.add(motion)
        self.dirty = False
        #: Lines saying what the last merging save took from the disk's version (empty if nothing).
        self.merge_notes: list[str] = []
        # The file as this object last read or wrote it: (path, bytes); the base of a merge.
        self._base: tuple[Path, bytes] | None = None

    # --- reading -------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path) -> "Library":
        """Load a library file; ``LibraryError`` (and no object) if anything is wrong."""
        data = fmt.read_file(Path(path), str(path))
        motions, gestures, sounds, shows = decode_all(data, str(path))
        lib = cls(motions, path=path, gestures=gestures)
        lib.sounds, lib.shows = sounds, shows
        lib._base = (Path(path), data)
        return lib

    @classmethod
    def open_or_create(cls, path: str | Path) -> "Library":
        """Load ``path`` if it exists, else a new empty library that will save there."""
        path = Path(path)
        if not path.exists():
            return cls(path=path)
        return cls.load(path)

    def __len__(self) -> int:
        return len(self._motions)

    def __iter__(self) -> Iterator[Motion]:
        return iter(list(self._motions))

    def __contains__(self, name: object) -> bool:
        return any(m.name == name for m in self._motions)

    def __getitem__(self, name: str) -> Motion:
        return self.get(name)

    def names(self) -> list[str]:
        """Motion names in library order."""
        return [m.name for m in self._motions]

    def get(self, name: str) -> Motion:
        """The motion called ``name``; ``LibraryError`` listing the names if absent."""
        for m in self._motions:
            if m.name == name:
                return m
        have = ", ".join(repr(n) for n in self.names()) or "none"
        raise LibraryError(f"library has no motion {name!r} (it has {have})")

    def find(self, tag: str) -> list[Motion]:
        """Motions carrying ``tag``."""
        return [m for m in self._motions if tag in m.tags]

    # --- changing ------------------------------------------------------------
    def mark_dirty(self) -> None:
        """Record that a motion was changed in place."""
        self.dirty = True

    def add(self, motion: Motion, on_clash: str = "error") -> str:
        """Add ``motion`` (stored as given, not copied); return the name it got.

        Parameters
        ----------
        on_clash : {"error", "rename", "replace", "skip"}
            If the name is taken: raise, add as ``"name (2)"``, replace the old
            motion in its place, or leave the library as it is.
        """
        if on_clash not in CLASH_POLICIES:
            raise LibraryError(f"on_clash must be one of {CLASH_POLICIES}, got {on_clash!r}")
        problem = name_problem(motion.name)
        if problem:
            raise LibraryError(f"motion name {problem}")
        if motion.name in self:
            if on_clash == "error":
                raise LibraryError(f"library already has a motion {motion.name!r}")
            if on_clash == "skip":
                return motion.name
            if on_clash == "replace":
                i = self.names().index(motion.name)
                self._motions[i] = motion   # its soundtrack stays: retraining keeps the motion's sound
                self.dirty = True
                return motion.name
            motion.name = unique_name(motion.name, set(self.names()))
        self._motions.append(motion)
        self.dirty = True
        return motion.name

    def remove(self, name: str) -> Motion:
        """Remove and return the motion ``name``."""
        motion = self.get(name)
        self._motions.remove(motion)
        self.sounds.pop(name, None)
        for show in self.shows.values():       # a show goes on without the motion removed
            show.items = [i for i in show.items if i.motion != name]
        self.dirty = True
        return motion

    def rename(self, old: str, new: str) -> None:
        """Rename a motion; the new name must be valid and free."""
        motion = self.get(old)
        problem = name_problem(new)
        if problem:
            raise LibraryError(f"new name {problem}")
        if new == old:
            return
        if new in self:
            raise LibraryError(f"library already has a motion {new!r}")
        motion.name = new
        if old in self.sounds:
            self.sounds[new] = self.sounds.pop(old)
        for show in self.shows.values():
            for item in show.items:
                if item.motion == old:
                    item.motion = new
        motion.touch()
        self.dirty = True

    def set_sound(self, name: str, sound) -> None:
        """Give motion ``name`` a soundtrack (a ``Soundtrack``, already checked), or remove it (None)."""
        motion = self.get(name)
        if sound is None:
            if self.sounds.pop(name, None) is None:
                return
        else:
            self.sounds[name] = sound
        motion.touch()
        self.dirty = True

    def tag(self, name: str, *tags: str) -> None:
        """Add tags (already present ones are kept once)."""
        motion = self.get(name)
        for tag in tags:
            problem = name_problem(tag)
            if problem:
                raise LibraryError(f"tag {problem}")
        added = [t for t in dict.fromkeys(tags) if t not in motion.tags]
        if added:
            motion.tags.extend(added)
            motion.touch()
            self.dirty = True

    def untag(self, name: str, *tags: str) -> None:
        """Remove tags (absent ones are ignored)."""
        motion = self.get(name)
        kept = [t for t in motion.tags if t not in tags]
        if kept != motion.tags:
            motion.tags = kept
            motion.touch()
            self.dirty = True

    def set_notes(self, name: str, notes: str) -> None:
        """Replace a motion's notes."""
        if not isinstance(notes, str):
            raise LibraryError("notes must be a string")
        motion = self.get(name)
        if notes != motion.notes:
            motion.notes = notes
            motion.touch()
            self.dirty = True

    def duplicate(self, name: str, new_name: str | None = None) -> str:
        """Deep-copy a motion under ``new_name`` (default ``"name (2)"``...); return the new name."""
        source = self.get(name)
        twin = source.copy(new_name if new_name is not None else unique_name(name, set(self.names())))
        twin.created = twin.modified = now_iso()
        new = self.add(twin)
        if name in self.sounds:
            self.sounds[new] = self.sounds[name]
        return new

    def merge(self, other: "Library", on_clash: str = "rename") -> list[str]:
        """Add deep copies of every motion of ``other``, with their sounds, and its shows; return the
        names the motions got.

        With ``on_clash="rename"`` a clashing motion (or show) gets ``"name (2)"``; with
        ``"replace"`` it replaces ours; ``"skip"`` keeps ours; ``"error"`` raises
        before anything is added. A merged show plays the motions it played in
        ``other``: its items follow their motions' new names (with ``"skip"``, ours).
        """
        import copy

        if on_clash == "error":
            clashes = [n for n in other.names() if n in self]
            if clashes:
                raise LibraryError(f"both libraries have a motion {clashes[0]!r}")
            clashes = [n for n in other.shows if n in self.shows]
            if clashes:
                raise LibraryError(f"both libraries have a show {clashes[0]!r}")
        names, renamed = [], {}
        for m in other:
            had = m.name in self and on_clash == "skip"
            names.append(self.add(m.copy(), on_clash=on_clash))
            renamed[m.name] = names[-1]
            if not had and m.name in other.sounds:
                self.sounds[names[-1]] = other.sounds[m.name]
        merged_any = False
        for show in other.shows.values():
            if show.name in self.shows and on_clash == "skip":
                continue
            name = unique_name(show.name, self.shows) if on_clash == "rename" else show.name
            merged = copy.deepcopy(show)
            merged.name = name
            for item in merged.items:
                item.motion = renamed.get(item.motion, item.motion)
            self.shows[name] = merged
            merged_any = True
        if merged_any:
            self.mark_dirty()
        return names

    # --- writing -------------------------------------------------------------
    def to_bytes(self, compress: bool = True) -> bytes:
        """The library file's bytes (deterministic: same content, same bytes)."""
        doc, arrays = encode_library(self._motions)
        if self.gestures:
            from core.game.vocabulary import encode_vocabulary

            doc["gestures"] = encode_vocabulary(self.gestures, arrays)
        raw = {}
        if self.sounds:   # absent when there are none: such a library is byte-for-byte what it was
            from core.sound.library_sounds import encode_sounds

            doc["sounds"], raw = encode_sounds(self.sounds, self.names())
        if self.shows:
            from core.sound.shows import encode_shows

            doc["shows"] = encode_shows(self.shows, self.names())
        return fmt.pack(doc, arrays, compress=compress, raw_members=raw)

    def save(self, path: str | Path | None = None, backup: bool = True, compress: bool = True,
             on_disk_change: str = "overwrite", lock_timeout_s: float = DEFAULT_TIMEOUT_S,
             on_wait=None) -> Path:
        """Write the library atomically under its advisory lock; return the path written.

        The bytes are decoded and checked before anything touches the disk, so
        a library that could not be loaded back is never written. The old file
        (if any) is kept as ``<path>.bak``.

        Parameters
        ----------
        path : str or Path, optional
            Default: the file the library was loaded from or last saved to.
        on_disk_change : {"overwrite", "merge"}
            If the file is the one this library was loaded from or saved to and
            another program has saved it since: replace it (the default; a
            caller holding :func:`~.lock.library_lock` over its whole
            load-edit-save never meets this case), or first merge the other
            program's changes into this library (:mod:`.merge`; what was taken
            is listed in :attr:`merge_notes`).
        lock_timeout_s : float
            Longest wait (s) for another program's save to finish.
        on_wait : callable, optional
            Called with a message if the lock is busy (see :func:`~.lock.library_lock`).

        Raises
        ------
        LibraryError
            No path given, a motion cannot be stored, the lock stayed busy
            (:class:`~.lock.LibraryLockedError`), or writing failed (the file
            on disk is then unchanged).
        """
        if on_disk_change not in DISK_CHANGE_POLICIES:
            raise LibraryError(f"on_disk_change must be one of {DISK_CHANGE_POLICIES}, got {on_disk_change!r}")
        target = Path(path) if path is not None else self.path
        if target is None:
            raise LibraryError("library has no file yet: give a path to save to")
        data = self.to_bytes(compress=compress)
        decode_bytes(data, label=f"{target} (before writing)")
        self.merge_notes = []
        with library_lock(target, lock_timeout_s, on_wait):
            if on_disk_change == "merge":
                data = self._merge_disk_changes(target, data, compress)
            remove_stale_temporaries(target)
            try:
                atomic_write_bytes(target, data, keep_backup=backup)
            except OSError as exc:
                raise LibraryError(f"{target}: could not save ({exc.strerror or exc}); "
                                   "the file is unchanged") from None
        self.path = target
        self._base = (target, data)
        self.dirty = False
        return target

    def _merge_disk_changes(self, target: Path, data: bytes, compress: bool) -> bytes:
        """Under the lock: merge what another program saved to ``target`` since our base; new bytes to write."""
        from core.io.library.merge import merge_versions

        if self._base is not None:
            base_path, base_bytes = self._base
            if not _same_path(base_path, target):
                return data  # saving over another file (Save As): the caller chose to replace it
        elif self.path is not None and _same_path(self.path, target):
            base_bytes = None  # created here and never written: all that is on disk is another program's
        else:
            return data
        if not target.exists():
            return data
        on_disk = fmt.read_file(target, str(target))
        if on_disk == data or on_disk == base_bytes:
            return data
        base, base_gestures = (_decode_full(base_bytes, f"{target} (as last read)") if base_bytes is not None
                               else ([], None))
        theirs, their_gestures, their_sounds, their_shows = decode_all(on_disk, str(target))
        # Soundtracks follow their motion objects (the merge may rename the disk's copy).
        by_id = {id(m): self.sounds[m.name] for m in self._motions if m.name in self.sounds}
        by_id.update({id(m): their_sounds[m.name] for m in theirs if m.name in their_sounds})
        merged, notes = merge_versions(base, list(self._motions), theirs)
        self._motions = []
        for motion in merged:
            self.add(motion)
        self.sounds = {m.name: by_id[id(m)] for m in merged if id(m) in by_id}
        # Shows: ours, plus the file's shows we do not have; references to motions gone are dropped.
        shows = dict(their_shows)
        shows.update(self.shows)
        for show in shows.values():
            show.items = [i for i in show.items if i.motion in self]
        self.shows = shows
        # The vocabulary merges as one unit: the disk's if only the disk changed it, else ours.
        if base_gestures is not None and _vocabulary_bytes(self.gestures) == _vocabulary_bytes(base_gestures) \
                and _vocabulary_bytes(their_gestures) != _vocabulary_bytes(base_gestures):
            self.gestures = their_gestures
            notes = notes + ["gesture vocabulary: took the version saved by another program"]
        self.merge_notes = notes
        data = self.to_bytes(compress=compress)
        decode_bytes(data, label=f"{target} (merged, before writing)")
        return data


def _vocabulary_bytes(vocab) -> bytes:
    from core.game.vocabulary import encode_vocabulary

    arrays: dict = {}
    return fmt.pack({"gestures": encode_vocabulary(vocab, arrays)}, arrays) if vocab else b""


def _same_path(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return a.absolute() == b.absolute()


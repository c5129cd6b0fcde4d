"""The motion library: an ordered set of uniquely named motions, saved safely.

``Library.load(path)`` returns a new object or raises :class:`LibraryError`, so
a caller's current library is only replaced when a load fully succeeds.
``save()`` checks that the bytes it is about to write load back, then writes
them atomically (temporary file, fsync, rename), keeping the previous file as
``LIB.bak``, while holding the file's advisory lock (:mod:`.lock`). With
``on_disk_change="merge"`` a save first merges what another program saved
since this library was loaded (:mod:`.merge`) instead of overwriting it.

Split by idea: reading a file into its parts is :mod:`.decode`, writing and
the safe save :mod:`.saving`; this module holds the in-memory library (its
motions, sounds, shows and the operations on them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from core.errors import LibraryError
from core.io.library import format as fmt
from core.io.library.decode import (  # noqa: F401 - re-exported: older imports name them here
    _decode_all_parts, _decode_document, _decode_full, _TOP_KEYS, decode_all, decode_bytes, decode_parts)
from core.io.library.motion import Motion, name_problem, now_iso
from core.io.library.saving import (  # noqa: F401 - re-exported
    DISK_CHANGE_POLICIES, LibrarySaving, _same_path, _vocabulary_bytes)

#: How name clashes are resolved by :meth:`Library.add` and :meth:`Library.merge`.
CLASH_POLICIES = ("error", "rename", "replace", "skip")


def unique_name(base: str, taken) -> str:
    """``base`` if free, else ``"base (2)"``, ``"base (3)"`` ... (the first free one)."""
    if base not in taken:
        return base
    k = 2
    while f"{base} ({k})" in taken:
        k += 1
    return f"{base} ({k})"


class Library(LibrarySaving):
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

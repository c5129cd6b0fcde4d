"""Writing a library: its bytes, the atomic save under the lock, merging disk changes (a mixin).

:meth:`LibrarySaving.save` checks that the bytes it is about to write load
back, then writes them atomically (temporary file, fsync, rename, previous
file kept as ``LIB.bak``) while holding the file's advisory lock
(:mod:`.lock`); with ``on_disk_change="merge"`` it first merges what another
program saved since this library was loaded (:mod:`.merge`). Separate from
:class:`~core.io.library.library.Library` (the in-memory set of motions)
because it is about getting those safely onto the disk.
"""

from __future__ import annotations

from pathlib import Path

from core.errors import LibraryError
from core.io.atomic import atomic_write_bytes, remove_stale_temporaries
from core.io.library import format as fmt
from core.io.library.codec import encode_library
from core.io.library.decode import _decode_full, decode_all, decode_bytes
from core.io.library.lock import DEFAULT_TIMEOUT_S, library_lock

#: What :meth:`Library.save` does when the file changed on disk since this library read or wrote it.
DISK_CHANGE_POLICIES = ("overwrite", "merge")


class LibrarySaving:
    """Saving methods of Library; relies on its ``_motions``, ``gestures``, ``sounds``, ``shows``, ``path``, ``add``..."""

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

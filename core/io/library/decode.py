"""Reading a whole library file into its parts (split off :mod:`core.io.library.library`).

A file (or its bytes) is read (:mod:`.format`), its ``format`` field
checked, migrated to the current schema (:mod:`.migrate`), its top-level
fields checked, and decoded into motions (:mod:`.validate`), the gesture
vocabulary (:mod:`core.game.vocabulary`), soundtracks
(:mod:`core.sound.library_sounds`) and shows (:mod:`core.sound.shows`).
Separate from the :class:`~core.io.library.library.Library` object because
it is the file side: it builds nothing in memory but the parts, and raises
:class:`~core.errors.LibraryError` naming file, motion and field.
"""

from __future__ import annotations

from pathlib import Path

from core.errors import LibraryError
from core.io.library import format as fmt
from core.io.library.migrate import migrate
from core.io.library.motion import Motion
from core.io.library.validate import decode_library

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

"""Soundtracks inside a motion library: the optional top-level ``"sounds"`` field and its members.

``library.json`` gains (schema version unchanged: a library without sounds is
byte-for-byte what it was, and the field is optional)::

    "sounds": [{"motion": "wave", "member": "sounds/s0000.ogg", "sha256": "...", "filename": "wave.ogg",
                "format": "OGG", "subtype": "VORBIS", "samplerate": 44100, "channels": 2, "frames": 441000}]

and the ZIP holds each sound's bytes as they were given, stored (not deflated:
audio codecs do not deflate), under ``sounds/``. Loading checks every field,
the checksum and the header; a sound naming a motion the library does not hold,
a member used twice or left over, a header that disagrees with the entry, all
raise :class:`LibraryError` naming the file, the motion and the field.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

from core.errors import LibraryError
from core.sound.soundtrack import FORMATS, Soundtrack, SoundError

#: Members of the container that hold sounds.
SOUND_PREFIX = "sounds/"
_MEMBER_RX = re.compile(r"^sounds/s[0-9]{4,6}\.(wav|flac|ogg|mp3)$")
_KEYS = {"motion", "member", "sha256", "filename", "format", "subtype", "samplerate", "channels", "frames"}


def split_members(members: Mapping[str, bytes]) -> tuple[dict[str, bytes], dict[str, bytes]]:
    """(everything else, sound members)."""
    rest = {k: v for k, v in members.items() if not k.startswith(SOUND_PREFIX)}
    return rest, {k: v for k, v in members.items() if k.startswith(SOUND_PREFIX)}


def encode_sounds(sounds: Mapping[str, Soundtrack], motion_names: Iterable[str]) -> tuple[list, dict[str, bytes]]:
    """Document entries and member bytes, in library motion order (deterministic)."""
    entries, blobs = [], {}
    order = list(motion_names)
    unknown = sorted(set(sounds) - set(order))
    if unknown:
        raise LibraryError(f"soundtrack of motion {unknown[0]!r}: the library has no such motion")
    for i, name in enumerate(n for n in order if n in sounds):
        snd = sounds[name]
        member = f"{SOUND_PREFIX}s{i:04d}.{snd.extension}"
        blobs[member] = snd.data
        info = snd.info
        entries.append({"motion": name, "member": member, "sha256": snd.sha256, "filename": snd.filename,
                        "format": info.format, "subtype": info.subtype, "samplerate": info.samplerate,
                        "channels": info.channels, "frames": info.frames})
    return entries, blobs


def decode_sounds(raw: object, members: Mapping[str, bytes], motion_names: Iterable[str],
                  label: str) -> dict[str, Soundtrack]:
    """Validate the ``"sounds"`` field against the sound members; motion name -> Soundtrack."""
    names = set(motion_names)
    if raw is None:
        raw = []
    if not isinstance(raw, list):
        raise LibraryError(f"{label}: document: field 'sounds' must be a list, got {type(raw).__name__}")
    out: dict[str, Soundtrack] = {}
    used: set[str] = set()
    for i, entry in enumerate(raw):
        where = f"{label}: sound {i}"
        if not isinstance(entry, dict):
            raise LibraryError(f"{where}: must be an object")
        motion = entry.get("motion")
        if isinstance(motion, str):
            where = f"{label}: soundtrack of motion {motion!r}"
        extra, missing = sorted(set(entry) - _KEYS), sorted(_KEYS - set(entry))
        if extra:
            raise LibraryError(f"{where}: unknown field {extra[0]!r}")
        if missing:
            raise LibraryError(f"{where}: field {missing[0]!r} is missing")
        if not isinstance(motion, str) or motion not in names:
            raise LibraryError(f"{where}: field 'motion': the library has no motion {motion!r}")
        if motion in out:
            raise LibraryError(f"{where}: field 'motion': a motion has at most one soundtrack")
        member = entry["member"]
        if not isinstance(member, str) or not _MEMBER_RX.match(member):
            raise LibraryError(f"{where}: field 'member': bad member name {member!r}")
        if member in used:
            raise LibraryError(f"{where}: field 'member': {member!r} is used twice")
        if member not in members:
            raise LibraryError(f"{where}: field 'member': {member!r} is not in the file")
        used.add(member)
        for key in ("sha256", "filename", "format", "subtype"):
            if not isinstance(entry[key], str):
                raise LibraryError(f"{where}: field {key!r} must be a string")
        for key in ("samplerate", "channels", "frames"):
            v = entry[key]
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise LibraryError(f"{where}: field {key!r} must be a positive integer, got {v!r}")
        if entry["format"] not in FORMATS or FORMATS[entry["format"]] != member.rsplit(".", 1)[1]:
            raise LibraryError(f"{where}: field 'format': {entry['format']!r} does not match member {member!r}")
        try:
            snd = Soundtrack.from_bytes(members[member], f"{where}: member {member!r}", sha256=entry["sha256"],
                                        full=False, filename=entry["filename"])
        except SoundError as exc:
            text = str(exc)
            if "checksum mismatch" in text:
                text = f"{where}: member {member!r}: checksum mismatch (the data is corrupt)"
            raise LibraryError(text) from None
        info = snd.info
        for key in ("format", "subtype", "samplerate", "channels"):
            if getattr(info, key) != entry[key]:
                raise LibraryError(f"{where}: field {key!r} is {entry[key]!r}, the sound's header says "
                                   f"{getattr(info, key)!r}")
        # The entry holds the frame count that decoded when the sound was added (MP3 headers estimate).
        snd.info = type(info)(info.format, info.subtype, info.samplerate, info.channels, entry["frames"])
        out[motion] = snd
    left = sorted(set(members) - used)
    if left:
        raise LibraryError(f"{label}: member {left[0]!r} is not listed in field 'sounds'")
    return out

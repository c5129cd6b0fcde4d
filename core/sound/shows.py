"""Shows: an ordered list of library motions, each with its soundtrack and "say" events.

Stored in the motion library as the optional top-level field ``"shows"``
(schema version unchanged)::

    "shows": [{"name": "opening", "items": [
        {"motion": "wave", "seconds": null, "say": [{"at": 0.5, "text": "hello everybody", "voice": "en-us"}]},
        {"motion": "bow", "seconds": 4.0, "say": []}]}]

``seconds`` null: the item lasts as long as its motion and its sound (the
longer). Transitions between items are the engine's own (the player's goal
change while playing, a critically damped blend otherwise), so a show never
jumps. A say event is spoken by espeak-ng at ``at`` seconds into its item, on
the item's audio clock: the speech is mixed into the item's soundtrack (or
becomes it), so it is aligned with the motion exactly like a soundtrack.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from core.errors import LibraryError

_NAME_MAX = 200
_SHOW_KEYS = {"name", "items"}
_ITEM_KEYS = {"motion", "seconds", "say"}
_SAY_KEYS = {"at", "text", "voice"}
_VOICE_RX = re.compile(r"^[A-Za-z0-9_+-]{1,40}$")


@dataclass
class SayEvent:
    """Speak ``text`` with ``voice`` at ``at`` seconds into the item."""

    at: float
    text: str
    voice: str = "en-us"


@dataclass
class ShowItem:
    motion: str
    seconds: float | None = None
    say: list[SayEvent] = field(default_factory=list)


@dataclass
class Show:
    name: str
    items: list[ShowItem] = field(default_factory=list)


def encode_shows(shows: dict[str, Show], motion_names) -> list:
    names = set(motion_names)
    out = []
    for show in shows.values():
        for item in show.items:
            if item.motion not in names:
                raise LibraryError(f"show {show.name!r}: motion {item.motion!r} is not in the library")
        out.append({"name": show.name, "items": [
            {"motion": i.motion, "seconds": i.seconds,
             "say": [{"at": e.at, "text": e.text, "voice": e.voice} for e in i.say]} for i in show.items]})
    return out


def _num(v, where: str, allow_none: bool = False) -> float | None:
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
        raise LibraryError(f"{where}: must be a number >= 0{' or null' if allow_none else ''}, got {v!r}")
    return float(v)


def decode_shows(raw: object, motion_names, label: str) -> dict[str, Show]:
    """Validate the ``"shows"`` field; name -> Show. ``LibraryError`` naming file, show, item and field."""
    if raw is None:
        return {}
    if not isinstance(raw, list):
        raise LibraryError(f"{label}: document: field 'shows' must be a list, got {type(raw).__name__}")
    names = set(motion_names)
    shows: dict[str, Show] = {}
    for k, s in enumerate(raw):
        where = f"{label}: show {k}"
        if not isinstance(s, dict) or set(s) != _SHOW_KEYS:
            raise LibraryError(f"{where}: must be an object with fields {sorted(_SHOW_KEYS)}")
        name = s["name"]
        if not isinstance(name, str) or not name.strip() or len(name) > _NAME_MAX:
            raise LibraryError(f"{where}: field 'name' must be a non-empty string of at most {_NAME_MAX} characters")
        where = f"{label}: show {name!r}"
        if name in shows:
            raise LibraryError(f"{where}: the name is used twice")
        if not isinstance(s["items"], list):
            raise LibraryError(f"{where}: field 'items' must be a list")
        items = []
        for i, it in enumerate(s["items"]):
            w = f"{where}, item {i + 1}"
            if not isinstance(it, dict) or set(it) != _ITEM_KEYS:
                raise LibraryError(f"{w}: must be an object with fields {sorted(_ITEM_KEYS)}")
            if it["motion"] not in names:
                raise LibraryError(f"{w}: field 'motion': the library has no motion {it['motion']!r}")
            if not isinstance(it["say"], list):
                raise LibraryError(f"{w}: field 'say' must be a list")
            says = []
            for j, e in enumerate(it["say"]):
                we = f"{w}, say {j + 1}"
                if not isinstance(e, dict) or set(e) != _SAY_KEYS:
                    raise LibraryError(f"{we}: must be an object with fields {sorted(_SAY_KEYS)}")
                if not isinstance(e["text"], str) or not e["text"].strip() or len(e["text"]) > 2000:
                    raise LibraryError(f"{we}: field 'text' must be 1-2000 characters")
                if not isinstance(e["voice"], str) or not _VOICE_RX.match(e["voice"]):
                    raise LibraryError(f"{we}: field 'voice' must be an espeak-ng voice name, got {e['voice']!r}")
                says.append(SayEvent(_num(e["at"], f"{we}: field 'at'"), e["text"], e["voice"]))
            items.append(ShowItem(it["motion"], _num(it["seconds"], f"{w}: field 'seconds'", True), says))
        shows[name] = Show(name, items)
    return shows


def parse_say(text: str) -> SayEvent:
    """``AT:TEXT`` or ``AT:VOICE:TEXT`` (the command line's ``--say``)."""
    at, _, rest = text.partition(":")
    try:
        t = float(at)
    except ValueError:
        raise LibraryError(f"--say {text!r}: expected AT:TEXT or AT:VOICE:TEXT, AT in seconds") from None
    voice, sep, spoken = rest.partition(":")
    if not sep or not _VOICE_RX.match(voice):
        voice, spoken = "en-us", rest
    if not spoken.strip() or not (t >= 0 and math.isfinite(t)):
        raise LibraryError(f"--say {text!r}: needs a time >= 0 and a text")
    return SayEvent(t, spoken, voice)

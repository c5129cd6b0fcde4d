"""The gesture vocabulary: named gesture classes with their labelled takes, stored in the motion library.

A library file may hold an optional top-level field ``"gestures"`` (docs/game.md)::

    "gestures": {
     "classes": [
      {"id": "g0000", "name": "wave", "symmetric": true, "response": "bow", "notes": "",
       "takes": [ {recording entry, arrays under arrays/g0000/t000.*}, ... ]}
     ],
     "null_takes": [ {recording entry, arrays under arrays/gnull/t000.*}, ... ]
    }

A take is stored exactly like a motion's recording (same entry, same checks).
``response`` is the name of the motion a recognised gesture plays in Command
mode, :data:`STOP_RESPONSE` for "stop everything", or null. Null takes are idle
and random motion: the spotter's "no gesture" class.

The recogniser's model is never stored; it is refitted from the takes
(well under a second), so a stored vocabulary cannot disagree with its model.
A library without gestures is written without the field, byte for byte as
before.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from core.errors import LibraryError
from core.skeleton import SkeletonClip

#: ``response`` meaning "stop all playback". In the file it is the separate flag ``"stop": true`` (a motion
#: may be called anything, even "@stop"), so the two can never be confused on disk.
STOP_RESPONSE = "@stop"
#: Id of the member folder of the null takes.
NULL_ID = "gnull"
_CLASS_KEYS = {"id", "name", "symmetric", "response", "stop", "notes", "takes"}
_TOP_KEYS = {"classes", "null_takes"}


@dataclass
class GestureClass:
    """One gesture: a name, its takes and what it does in Command mode.

    Attributes
    ----------
    name : str
        Unique in the vocabulary; same rules as motion names, and not starting with ``_``.
    takes : list of SkeletonClip
        Labelled examples (3 are enough to start).
    symmetric : bool
        The mirror image is the same gesture (a wave with either hand).
    response : str or None
        Motion to play, :data:`STOP_RESPONSE`, or None (recognised, does nothing).
    notes : str
    """

    name: str
    takes: list[SkeletonClip] = field(default_factory=list)
    symmetric: bool = False
    response: str | None = None
    notes: str = ""


@dataclass
class GestureVocabulary:
    """The gesture classes of a library and its null (no-gesture) takes."""

    classes: list[GestureClass] = field(default_factory=list)
    null_takes: list[SkeletonClip] = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.classes or self.null_takes)

    def names(self) -> list[str]:
        return [c.name for c in self.classes]

    def get(self, name: str) -> GestureClass:
        """The class ``name``; ``LibraryError`` listing the names if absent."""
        for c in self.classes:
            if c.name == name:
                return c
        raise LibraryError(f"vocabulary has no gesture {name!r} (it has {', '.join(map(repr, self.names())) or 'none'})")

    def add_class(self, name: str, symmetric: bool = False, response: str | None = None) -> GestureClass:
        """Add an empty class; ``LibraryError`` for a bad or taken name."""
        problem = gesture_name_problem(name)
        if problem:
            raise LibraryError(f"gesture name {problem}")
        if name in self.names():
            raise LibraryError(f"vocabulary already has a gesture {name!r}")
        cls = GestureClass(name, [], bool(symmetric), response)
        self.classes.append(cls)
        return cls

    def add_take(self, name: str, take: SkeletonClip) -> int:
        """Append a take to class ``name`` (created if new); return its number of takes."""
        cls = self.get(name) if name in self.names() else self.add_class(name)
        cls.takes.append(take)
        return len(cls.takes)

    def remove(self, name: str) -> GestureClass:
        cls = self.get(name)
        self.classes.remove(cls)
        return cls

    def bindings(self) -> dict[str, str | None]:
        """Gesture -> response (the Command-mode table)."""
        return {c.name: c.response for c in self.classes}

    def training_takes(self) -> list[tuple[str, SkeletonClip]]:
        """(label, take) pairs for :meth:`GestureRecogniser.fit`, null takes labelled ``NULL_CLASS``."""
        from core.game.recogniser import NULL_CLASS

        out = [(c.name, t) for c in self.classes for t in c.takes]
        return out + [(NULL_CLASS, t) for t in self.null_takes]

    def symmetric_names(self) -> set[str]:
        return {c.name for c in self.classes if c.symmetric}

    def fit(self, progress=None):
        """A :class:`~core.game.recogniser.GestureRecogniser` trained on this vocabulary."""
        from core.game.recogniser import GestureRecogniser

        return GestureRecogniser().fit(self.training_takes(), self.symmetric_names(), progress=progress)


def gesture_name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a gesture (None if it can)."""
    from core.io.library.motion import name_problem

    problem = name_problem(name)
    if problem:
        return problem
    if str(name).startswith("_"):
        return f"{name!r} starts with '_' (reserved for the null class)"
    return None


# --- storage -------------------------------------------------------------------------------------
def encode_vocabulary(vocab: GestureVocabulary, arrays: dict[str, np.ndarray]) -> dict:
    """The ``"gestures"`` document field; take arrays are added to ``arrays``.

    Raises
    ------
    LibraryError
        A bad or duplicate class name, or a take whose metadata is not JSON-safe.
    """
    from core.io.library.codec import encode_recording

    def takes_entry(gid: str, takes: list[SkeletonClip], where: str) -> list[dict]:
        out = []
        for k, take in enumerate(takes):
            def put(name: str, array: np.ndarray, dtype, _k=k) -> str:
                member = f"arrays/{gid}/{name}.npy"
                arrays[member] = np.ascontiguousarray(array, dtype=dtype)
                return member
            out.append(encode_recording(take, put, f"{where}, take {k + 1}", prefix=f"t{k:03d}."))
        return out

    classes, seen = [], set()
    for i, cls in enumerate(vocab.classes):
        problem = gesture_name_problem(cls.name)
        if problem:
            raise LibraryError(f"gesture {i + 1}: name {problem}")
        if cls.name in seen:
            raise LibraryError(f"two gestures are called {cls.name!r}")
        seen.add(cls.name)
        gid = f"g{i:04d}"
        stop = cls.response == STOP_RESPONSE
        classes.append({"id": gid, "name": cls.name, "symmetric": bool(cls.symmetric),
                        "response": None if stop else cls.response, "stop": stop, "notes": cls.notes,
                        "takes": takes_entry(gid, cls.takes, f"gesture {cls.name!r}")})
    return {"classes": classes, "null_takes": takes_entry(NULL_ID, vocab.null_takes, "null takes")}


def decode_vocabulary(raw: object, arrays: Mapping[str, np.ndarray], label: str) -> tuple[GestureVocabulary, set[str]]:
    """Validate the ``"gestures"`` field and build the vocabulary.

    Returns
    -------
    (GestureVocabulary, set of str)
        The vocabulary and the array members it used (the motions must not use them).

    Raises
    ------
    LibraryError
        Anything wrong; the message names the file, the gesture, the take and the field.
    """
    from core.io.library.validate import _Ctx, _decode_recording, _exact_keys

    ctx = _Ctx(label, arrays)
    top = _exact_keys(ctx, "gestures", raw, _TOP_KEYS)
    if not isinstance(top["classes"], list):
        raise ctx.fail("gestures", "field 'classes' must be a list")

    def takes(where: str, value: object, gid: str) -> list[SkeletonClip]:
        if not isinstance(value, list):
            raise ctx.fail(where, "field 'takes' must be a list")
        return [_decode_recording(ctx, f"{where}, take {k + 1}", t, gid) for k, t in enumerate(value)]

    vocab = GestureVocabulary()
    ids: set[str] = set()
    for i, entry in enumerate(top["classes"]):
        where = f"gestures.classes[{i}]"
        c = _exact_keys(ctx, where, entry, _CLASS_KEYS)
        problem = gesture_name_problem(c["name"])
        if problem:
            raise ctx.fail(where, f"field 'name' {problem}")
        where = f"gesture {c['name']!r}"
        if c["name"] in vocab.names():
            raise ctx.fail(where, "the name is used by two gestures")
        gid = c["id"]
        if not isinstance(gid, str) or not gid.startswith("g") or gid == NULL_ID or gid in ids \
                or not gid[1:].isalnum():
            raise ctx.fail(where, f"field 'id' must be a unique 'g...' folder name, got {gid!r}")
        ids.add(gid)
        for key in ("symmetric", "stop"):
            if not isinstance(c[key], bool):
                raise ctx.fail(where, f"field {key!r} must be true or false, got {c[key]!r}")
        if c["response"] is not None and not isinstance(c["response"], str):
            raise ctx.fail(where, f"field 'response' must be a motion name or null, got {c['response']!r}")
        if c["stop"] and c["response"] is not None:
            raise ctx.fail(where, "a gesture bound to stop cannot also play a motion")
        if not isinstance(c["notes"], str):
            raise ctx.fail(where, "field 'notes' must be a string")
        vocab.classes.append(GestureClass(c["name"], takes(where, c["takes"], gid), c["symmetric"],
                                          STOP_RESPONSE if c["stop"] else c["response"], c["notes"]))
    vocab.null_takes = takes("gestures, null takes", top["null_takes"], NULL_ID)
    return vocab, ctx.used

"""Schema migrations: older library documents are upgraded one version at a time.

``MIGRATIONS[n]`` turns a version-``n`` document (and its members) into a
version-``n + 1`` one. Loading applies them in a chain up to
:data:`codec.SCHEMA_VERSION`; the file on disk is only rewritten in the new
version when the library is next saved (its previous content is then kept as
the ``.bak`` backup).

Version 0 was the draft format: motions as an object keyed by name, tags as
one comma-separated string, a single ``date``, ``optimizer`` spelled the
American way, no seed or settings, and no array index (so no checksums).
"""

from __future__ import annotations

from typing import Callable, Mapping

from core.errors import LibraryError
from core.io.library.codec import SCHEMA_VERSION
from core.io.library.format import INDEX_NAME, npy_to_array, sha256_hex

Members = dict[str, bytes]
Migration = Callable[[dict, Members], "tuple[dict, Members]"]


def _v0_to_v1(doc: dict, members: Members) -> tuple[dict, Members]:
    # v0 had no checksums: the index is built from the members as found.
    index = {}
    for member, blob in members.items():
        if member == INDEX_NAME:
            continue
        array = npy_to_array(blob, f"array {member!r}")
        index[member] = {"dtype": array.dtype.str, "shape": list(array.shape), "sha256": sha256_hex(blob)}
    motions = []
    raw_motions = doc["motions"]
    if not isinstance(raw_motions, dict):
        raise TypeError("field 'motions' must be an object keyed by name in version 0")
    for name, old in raw_motions.items():
        if not isinstance(old, dict):
            raise TypeError(f"motion {name!r} must be an object")
        tags = old.get("tags", "")
        if not isinstance(tags, str):
            raise TypeError(f"motion {name!r}: field 'tags' must be a comma-separated string in version 0")
        recording = old.get("recording")
        if isinstance(recording, dict):
            recording = dict(recording)
            recording.setdefault("orientations", None)
            recording["frames"] = _frames(index, recording)
        trajectories = {}
        for label, tr in (old.get("trajectories") or {}).items():
            tr = dict(tr)
            tr["frames"] = _frames(index, tr)
            trajectories[label] = tr
        motions.append({
            "id": old["id"],
            "name": name,
            "tags": [t.strip() for t in tags.split(",") if t.strip()],
            "notes": old.get("notes", ""),
            "created": old["date"],
            "modified": old["date"],
            "robot_profile": old.get("robot_profile"),
            "optimiser": old.get("optimizer"),
            "optimiser_settings": {},
            "seed": None,
            "metrics": old.get("metrics", {}),
            "recording": recording,
            "trajectories": trajectories,
            "model": old.get("model"),
        })
    new = {"format": doc["format"], "schema_version": 1, "motions": motions, "arrays": index}
    return new, members


def _frames(index: dict, obj: dict) -> int:
    entry = index.get(obj.get("times"))
    if entry is None or len(entry["shape"]) != 1:
        raise ValueError(f"array {obj.get('times')!r} of times is missing or not 1-D")
    return entry["shape"][0]


#: version n -> function upgrading a version-n document to version n + 1.
MIGRATIONS: dict[int, Migration] = {0: _v0_to_v1}


def migrate(doc: dict, members: Members, label: str, target: int = SCHEMA_VERSION,
            registry: Mapping[int, Migration] = MIGRATIONS) -> tuple[dict, Members]:
    """Upgrade ``doc`` (and its members) to schema version ``target``.

    Parameters
    ----------
    doc : dict
        Parsed document with an integer ``schema_version``.
    members : dict of str to bytes
        Container members (migrations may rename or rewrite them).
    label : str
        File name for messages.
    target : int
        Version to reach (the current one by default).
    registry : mapping
        Version -> migration (tests pass their own).

    Raises
    ------
    LibraryError
        The version is not an integer, is newer than ``target``, has no
        migration, or the old document is malformed.
    """
    version = doc.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise LibraryError(f"{label}: field 'schema_version' must be an integer, got {version!r}")
    if version > target:
        raise LibraryError(f"{label}: written by a newer program (schema_version {version}); "
                           f"this one reads up to {target}")
    while version < target:
        step = registry.get(version)
        if step is None:
            raise LibraryError(f"{label}: schema_version {version} is not supported (no migration to {version + 1})")
        try:
            doc, members = step(doc, dict(members))
        except LibraryError as exc:
            raise LibraryError(f"{label}: cannot upgrade from schema_version {version}: {exc}") from None
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise LibraryError(f"{label}: cannot upgrade from schema_version {version}: "
                               f"{type(exc).__name__}: {exc}") from None
        if not isinstance(doc, dict) or doc.get("schema_version") != version + 1:
            raise LibraryError(f"{label}: migration from schema_version {version} did not give version {version + 1}")
        version += 1
    return doc, members

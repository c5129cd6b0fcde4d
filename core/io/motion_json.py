"""Reading a learned-motion JSON file (``LearnedMotion.to_json``) safely.

Size, encoding and nesting are checked before the JSON parser runs
(:mod:`core.io.input_limits`), then :meth:`LearnedMotion.from_dict` checks
every field and the playback bounds (:mod:`core.upg.limits`). Any problem is
an :class:`~core.errors.InputFormatError` naming the file and the line, joint
or field.
"""

from __future__ import annotations

from pathlib import Path

from core.errors import InputFormatError
from core.io.input_limits import MAX_MOTION_JSON_BYTES, decode_text, parse_json, read_bytes_limited
from core.upg.model import LearnedMotion

_WHAT = "learned-motion JSON file"


def read_motion_json(path: str | Path) -> LearnedMotion:
    """Load and validate a learned motion.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    LearnedMotion

    Raises
    ------
    InputFormatError
        Missing, unreadable, oversized, binary, too deeply nested, not JSON,
        or not a valid motion (the message names the joint and field).
    """
    path = Path(path)
    text = decode_text(read_bytes_limited(path, MAX_MOTION_JSON_BYTES, _WHAT), path, _WHAT)
    data = parse_json(text, path, _WHAT)
    try:
        return LearnedMotion.from_dict(data)
    except (ValueError, TypeError) as exc:
        raise InputFormatError(f"not a learned motion: {exc}", path) from None

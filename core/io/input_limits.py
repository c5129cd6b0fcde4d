"""Size and nesting limits for every file the core parses, checked before the parse.

A hostile or damaged file must end in a clear :class:`~core.errors.InputFormatError`
(the CLI's exit code 2) naming the file and, where it applies, the line, never
in a ``MemoryError``, ``RecursionError`` or ``UnicodeDecodeError`` traceback,
and never after the whole file has been pulled into memory. So every reader
here first checks the file's size (before reading it, and again while reading:
``/dev/zero`` or a growing file has no honest size), decodes its text with an
error that names the file, and checks how deeply brackets nest before a
recursive parser (``json``, ``tomllib``) sees them.

The sizes are generous for real recordings (an hour of Kinect skeletons, a
long mocap session) and small enough that parsing stays within a few GB of
memory. The motion library's container limits (members, inflated sizes) are in
:mod:`core.io.library.format`.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from core.errors import InputFormatError

MiB = 2**20
#: A learned-motion JSON file; the largest motion :mod:`core.upg.limits` admits is ~40 MB of JSON.
MAX_MOTION_JSON_BYTES = 64 * MiB
#: MSR skeleton text (~740 bytes a frame: 100 minutes of 20-joint skeletons at 15 fps).
MAX_MSR_BYTES = 64 * MiB
#: Skeleton and joint-angle CSV (over an hour of 25-joint skeletons at 30 fps).
MAX_CSV_BYTES = 128 * MiB
#: BVH (about 20 minutes of 120 fps, 60-joint mocap).
MAX_BVH_BYTES = 256 * MiB
#: A robot profile (the Bioloid's is 3 KB).
MAX_PROFILE_BYTES = 1 * MiB
#: Deepest bracket nesting of a JSON document (a motion is 5 deep; ``meta`` is free-form).
MAX_JSON_DEPTH = 64
#: Deepest nesting of a TOML profile (tables and arrays; the Bioloid's is 2).
MAX_TOML_DEPTH = 16
#: Deepest BVH hierarchy (real skeletons are 10-20 deep, hands included) and most nodes.
MAX_BVH_DEPTH = 128
MAX_BVH_NODES = 4096

# A JSON string (escapes included); brackets inside strings do not nest.
_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
# TOML strings (multi-line first) and comments; newlines inside them are kept for line numbers.
_TOML_SKIP = re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"[^"\\\n]*(?:\\.[^"\\\n]*)*"|\'[^\'\n]*\'|#[^\n]*')
_CHUNK = 8 * MiB


def read_bytes_limited(path: str | Path, max_bytes: int, what: str) -> bytes:
    """The bytes of ``path``, refusing files larger than ``max_bytes`` before reading them.

    Parameters
    ----------
    path : str or Path
    max_bytes : int
    what : str
        What the file should be ("motion JSON", "BVH file"), for messages.

    Raises
    ------
    InputFormatError
        Missing, not a regular file, unreadable, or too large.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise InputFormatError(f"{what} is {size} bytes; at most {max_bytes} are read", path)
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)  # the size can lie (a device, a file being written)
    except FileNotFoundError:
        raise InputFormatError("file not found", path) from None
    except IsADirectoryError:
        raise InputFormatError(f"is a folder, not a {what}", path) from None
    except OSError as exc:
        raise InputFormatError(f"cannot read ({exc.strerror or exc})", path) from None
    if len(data) > max_bytes:
        raise InputFormatError(f"{what} is larger than {max_bytes} bytes; refusing to read it", path)
    return data


def decode_text(data: bytes, path: str | Path, what: str, encoding: str = "utf-8") -> str:
    """``data`` as text (a UTF-8 byte-order mark is dropped); ``InputFormatError`` naming the line if it is not."""
    try:
        text = data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputFormatError(f"not a {what}: byte 0x{data[exc.start]:02x} at offset {exc.start} is not "
                               f"{encoding.upper()} text (a binary file?)", path, line) from None
    return text[1:] if text.startswith("\ufeff") else text


def _first_too_deep(data: bytes, max_depth: int) -> int | None:
    """Offset of the first bracket nested deeper than ``max_depth`` in ``data`` (strings removed), or None."""
    if data.count(b"[") + data.count(b"{") <= max_depth:
        return None  # cannot nest deeper than the number of openers
    depth = 0
    for start in range(0, len(data), _CHUNK):  # chunks keep the masks small on large files
        block = np.frombuffer(data, dtype=np.uint8, count=min(_CHUNK, len(data) - start), offset=start)
        step = ((block == 0x5B) | (block == 0x7B)).astype(np.int8) - ((block == 0x5D) | (block == 0x7D))
        where = np.flatnonzero(step)
        if where.size == 0:
            continue
        running = depth + np.cumsum(step[where])
        deep = np.flatnonzero(running > max_depth)
        if deep.size:
            return start + int(where[deep[0]])
        depth = int(running[-1])
    return None


def check_json_depth(data: bytes | str, path: str | Path, max_depth: int = MAX_JSON_DEPTH) -> None:
    """Raise ``InputFormatError`` (file and line) if JSON brackets nest deeper than ``max_depth``.

    Brackets inside strings are ignored. JSON strings cannot hold raw
    newlines, so blanking them keeps line numbers right.
    """
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    if raw.count(b"[") + raw.count(b"{") <= max_depth:
        return
    stripped = _JSON_STRING.sub(b'""', raw)
    at = _first_too_deep(stripped, max_depth)
    if at is not None:
        raise InputFormatError(f"JSON nested more than {max_depth} levels deep", path,
                               stripped.count(b"\n", 0, at) + 1)


def parse_json(text: str | bytes, path: str | Path, what: str, max_depth: int = MAX_JSON_DEPTH) -> object:
    """``json.loads`` after the depth check; every failure is an ``InputFormatError`` naming the file and line."""
    check_json_depth(text, path, max_depth)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputFormatError(f"not a {what}: {exc.msg} (column {exc.colno})", path, exc.lineno) from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer of more than 4300 digits
        raise InputFormatError(f"not a {what}: {exc}", path) from None


def check_toml_depth(text: str, path: str | Path, max_depth: int = MAX_TOML_DEPTH) -> None:
    """Raise ``InputFormatError`` (file and line) if TOML arrays and inline tables nest deeper than ``max_depth``."""
    if text.count("[") + text.count("{") <= max_depth:
        return
    stripped = _TOML_SKIP.sub(lambda m: "\n" * m.group().count("\n"), text).encode("utf-8", "surrogatepass")
    at = _first_too_deep(stripped, max_depth)
    if at is not None:
        raise InputFormatError(f"TOML nested more than {max_depth} levels deep", path,
                               stripped.count(b"\n", 0, at) + 1)

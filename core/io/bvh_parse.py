"""BVH text <-> :class:`BvhData` (hierarchy + raw channel values), with line-numbered errors.

The grammar accepted is what real exporters write (CMU conversions,
MotionBuilder, Blender, Mixamo, 3ds Max)::

    HIERARCHY
    ROOT <name>            (more than one ROOT is accepted)
    {
      OFFSET x y z
      CHANNELS n <channel> ... (any order and subset of X/Y/Z position/rotation)
      JOINT <name> { ... }   (names may contain spaces; '{' may end the line)
      End Site { OFFSET x y z }
    }
    MOTION
    Frames: N
    Frame Time: dt
    N lines of sum(n) numbers

Every problem raises :class:`~core.errors.InputFormatError` naming the file
and line: unknown keyword or channel, channel count mismatch, unbalanced
braces, bad or missing ``Frames:``/``Frame Time:``, a motion line with the
wrong number of values, non-numeric or non-finite values, fewer or more frame
lines than ``Frames:`` says.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import InputFormatError
from core.io.input_limits import MAX_BVH_BYTES, MAX_BVH_DEPTH, MAX_BVH_NODES, read_bytes_limited

#: Channel names as BVH spells them (matched case-insensitively on read).
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}


@dataclass
class BvhJoint:
    """One node of a BVH hierarchy.

    Attributes
    ----------
    name : str
        As in the file; end sites are named ``<parent>_end``.
    parent : int
        Index of the parent node, -1 for a root.
    offset : ndarray, shape (3,)
        Rest translation from the parent, file units.
    channels : tuple of str
        Channel names in file order (empty for end sites).
    end_site : bool
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...] = ()
    end_site: bool = False


@dataclass
class BvhData:
    """A parsed BVH file.

    Attributes
    ----------
    joints : list of BvhJoint
        Depth-first file order (every parent before its children).
    frame_time : float
        Seconds per frame.
    motion : ndarray, shape (n_frames, n_channels)
        Channel values in file order (file units; rotations in degrees).
    source : str
    """

    joints: list[BvhJoint]
    frame_time: float
    motion: np.ndarray
    source: str = ""
    channel_start: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        starts, k = [], 0
        for j in self.joints:
            starts.append(k)
            k += len(j.channels)
        self.channel_start = starts
        self.motion = np.asarray(self.motion, dtype=np.float64).reshape(-1, k)

    @property
    def n_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    @property
    def n_frames(self) -> int:
        return int(self.motion.shape[0])


class _Tokens:
    """Whitespace tokens of the hierarchy section with their 1-based line numbers."""

    def __init__(self, lines: list[str], path: Path, end_line: int, end_what: str) -> None:
        self.items: list[tuple[str, int]] = []
        self.path = path
        self.end_line = end_line  # where the section stops: the MOTION line or the last line
        self.end_what = end_what
        for lineno, line in enumerate(lines, start=1):
            for tok in line.split():
                self.items.append((tok, lineno))
        self.pos = 0

    def peek(self) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise InputFormatError(f"{self.end_what} reached inside the hierarchy (a '}}' is missing)",
                                   self.path, self.end_line)
        return self.items[self.pos]

    def take(self) -> tuple[str, int]:
        item = self.peek()
        self.pos += 1
        return item

    def expect(self, word: str) -> int:
        tok, line = self.take()
        if tok.lower() != word.lower():
            raise InputFormatError(f"expected {word!r}, found {tok!r}", self.path, line)
        return line

    def rest_of_line(self, line: int) -> list[str]:
        """Tokens remaining on ``line`` (for names with spaces)."""
        out = []
        while self.pos < len(self.items) and self.items[self.pos][1] == line and self.items[self.pos][0] != "{":
            out.append(self.items[self.pos][0])
            self.pos += 1
        return out

    def number(self, what: str) -> float:
        tok, line = self.take()
        try:
            value = float(tok)
        except ValueError:
            raise InputFormatError(f"{what}: expected a number, found {tok!r}", self.path, line) from None
        if not math.isfinite(value):
            raise InputFormatError(f"{what}: non-finite value {tok!r}", self.path, line)
        return value


def _parse_node(tok: _Tokens, joints: list[BvhJoint], name: str, parent: int, end_site: bool,
                depth: int = 1) -> None:
    index = len(joints)
    # Bounded before recursing further: a hostile file nests 20,000 deep (RecursionError) or lists millions.
    if depth > MAX_BVH_DEPTH:
        raise InputFormatError(f"hierarchy nested more than {MAX_BVH_DEPTH} joints deep (at {name!r})",
                               tok.path, tok.items[tok.pos - 1][1] if tok.pos else 1)
    if index >= MAX_BVH_NODES:
        raise InputFormatError(f"hierarchy has more than {MAX_BVH_NODES} joints and end sites (at {name!r})",
                               tok.path, tok.items[tok.pos - 1][1] if tok.pos else 1)
    node = BvhJoint(name=name, parent=parent, offset=np.zeros(3), end_site=end_site)
    joints.append(node)
    tok.expect("{")
    have_offset = False
    while True:
        word, line = tok.take()
        key = word.upper()
        if key == "}":
            break
        if key == "OFFSET":
            node.offset = np.array([tok.number(f"OFFSET of {name!r}") for _ in range(3)])
            have_offset = True
        elif key == "CHANNELS" and not end_site:
            count_tok, count_line = tok.take()
            if not count_tok.isdigit():
                raise InputFormatError(f"CHANNELS of {name!r}: expected a channel count, found {count_tok!r}",
                                       tok.path, count_line)
            if len(count_tok) > 2 or int(count_tok) > len(CHANNEL_NAMES):  # (no int() of a 10^6-digit count)
                raise InputFormatError(f"CHANNELS of {name!r}: {count_tok[:12]!r} channels; a joint has at most "
                                       f"{len(CHANNEL_NAMES)}", tok.path, count_line)
            names = []
            for _ in range(int(count_tok)):
                ch, ch_line = tok.take()
                canonical = _CHANNEL_LOOKUP.get(ch.lower())
                if canonical is None:
                    raise InputFormatError(f"joint {name!r}: unknown channel {ch!r} (or fewer channels than the "
                                           f"count {count_tok}); channels are {', '.join(CHANNEL_NAMES)}",
                                           tok.path, ch_line)
                if canonical in names:
                    raise InputFormatError(f"joint {name!r}: channel {canonical} listed twice", tok.path, ch_line)
                names.append(canonical)
            nxt, nxt_line = tok.peek()
            if nxt_line == count_line and _CHANNEL_LOOKUP.get(nxt.lower()):
                raise InputFormatError(f"joint {name!r}: more channels listed than the count {count_tok}",
                                       tok.path, nxt_line)
            node.channels = tuple(names)
        elif key == "JOINT" and not end_site:
            child = " ".join(tok.rest_of_line(line))
            if not child:
                raise InputFormatError(f"{word} without a name", tok.path, line)
            _parse_node(tok, joints, child, index, end_site=False, depth=depth + 1)
        elif key == "END" and not end_site:
            tok.expect("Site")
            _parse_node(tok, joints, f"{name}_end", index, end_site=True, depth=depth + 1)
        elif key == "MOTION":
            raise InputFormatError(f"MOTION before the '}}' closing joint {name!r} (unbalanced braces)", tok.path, line)
        else:
            raise InputFormatError(f"unexpected {word!r} in {'End Site of ' if end_site else 'joint '}{name!r}",
                                   tok.path, line)
    if not have_offset:
        raise InputFormatError(f"{'End Site of' if end_site else 'joint'} {name!r} has no OFFSET", tok.path, line)


def read_bvh_text(path: str | Path) -> str:
    """The text of a BVH file (at most :data:`~core.io.input_limits.MAX_BVH_BYTES`).

    UTF-8 (with or without a byte-order mark), else Windows-1252/Latin-1,
    which some exporters use for joint names.

    Raises
    ------
    InputFormatError
        Missing, unreadable or oversized file.
    """
    data = read_bytes_limited(path, MAX_BVH_BYTES, "BVH file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return text[1:] if text.startswith("\ufeff") else text


_FRAMES = re.compile(r"^\s*frames\s*:\s*(\S+)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(r"^\s*frame\s+time\s*:\s*(\S+)\s*$", re.IGNORECASE)


def parse_bvh_text(text: str, path: str | Path = "<bvh>") -> BvhData:
    """Parse BVH text.

    Parameters
    ----------
    text : str
    path : str or Path
        Named in error messages.

    Returns
    -------
    BvhData

    Raises
    ------
    InputFormatError
        Malformed text; names the file and line.
    """
    path = Path(path)
    lines = text.splitlines()
    motion_at = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    first = next(((i, ln.split()[0]) for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None:
        raise InputFormatError("empty file", path, 1)
    if first[1].upper() != "HIERARCHY":
        raise InputFormatError(f"a BVH file starts with HIERARCHY, found {first[1]!r}", path, first[0] + 1)
    hierarchy = lines[: motion_at if motion_at is not None else len(lines)]
    if motion_at is None:
        tok = _Tokens(hierarchy, path, max(len(lines), 1), "end of file")
    else:
        tok = _Tokens(hierarchy, path, motion_at + 1, "MOTION")
    tok.expect("HIERARCHY")
    joints: list[BvhJoint] = []
    while tok.pos < len(tok.items):
        word, line = tok.take()
        if word.upper() != "ROOT":
            what = "unbalanced '}'" if word == "}" else f"expected ROOT, found {word!r}"
            raise InputFormatError(what, path, line)
        name = " ".join(tok.rest_of_line(line))
        if not name:
            raise InputFormatError("ROOT without a name", path, line)
        _parse_node(tok, joints, name, -1, end_site=False)
    if not joints:
        raise InputFormatError("no ROOT joint in the HIERARCHY section", path, len(hierarchy) or 1)
    if motion_at is None:
        raise InputFormatError("no MOTION section (file truncated?)", path, len(lines))
    n_frames, frame_time, first_data = _motion_header(lines, motion_at, path)
    n_channels = sum(len(j.channels) for j in joints)
    motion = _motion_values(lines, first_data, n_frames, n_channels, path)
    return BvhData(joints=joints, frame_time=frame_time, motion=motion, source=str(path))


def _next_nonblank(lines: list[str], i: int) -> int:
    while i < len(lines) and not lines[i].strip():
        i += 1
    return i


def _motion_header(lines: list[str], motion_at: int, path: Path) -> tuple[int, float, int]:
    i = _next_nonblank(lines, motion_at + 1)
    m = _FRAMES.match(lines[i]) if i < len(lines) else None
    if m is None:
        raise InputFormatError("expected 'Frames: N' after MOTION", path, min(i, len(lines) - 1) + 1)
    if not m.group(1).isdigit() or len(m.group(1)) > 12 or int(m.group(1)) == 0:  # (no int() of 10^6 digits)
        raise InputFormatError(f"'Frames:' needs a positive whole number, found {m.group(1)!r}", path, i + 1)
    n_frames = int(m.group(1))
    i = _next_nonblank(lines, i + 1)
    m = _FRAME_TIME.match(lines[i]) if i < len(lines) else None
    if m is None:
        raise InputFormatError("expected 'Frame Time: SECONDS' after 'Frames:'", path, min(i, len(lines) - 1) + 1)
    try:
        frame_time = float(m.group(1))
    except ValueError:
        frame_time = math.nan
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise InputFormatError(f"'Frame Time:' needs a positive number of seconds, found {m.group(1)!r}", path, i + 1)
    return n_frames, frame_time, i + 1


def _motion_values(lines: list[str], start: int, n_frames: int, n_channels: int, path: Path) -> np.ndarray:
    data = [i for i in range(start, len(lines)) if lines[i].strip()]  # 0-based indices of frame lines
    if len(data) > n_frames:
        raise InputFormatError(f"more frame lines than 'Frames: {n_frames}' says", path, data[n_frames] + 1)
    for i in data:
        count = len(lines[i].split())
        if count != n_channels:
            raise InputFormatError(f"motion line has {count} values, the hierarchy has {n_channels} channels",
                                   path, i + 1)
    if len(data) < n_frames:
        raise InputFormatError(f"truncated: {len(data)} frame lines, 'Frames:' says {n_frames}", path, len(lines))
    if n_channels == 0:
        return np.zeros((n_frames, 0))
    # numpy's C reader (the fastest option measured); on text it cannot read, the per-line pass
    # below finds the offending token for the message.
    try:
        flat = np.loadtxt([lines[i] for i in data], dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        for i in data:
            for p in lines[i].split():
                try:
                    float(p)
                except ValueError:
                    raise InputFormatError(f"non-numeric value {p!r} on a motion line", path, i + 1) from None
        flat = np.array([lines[i].split() for i in data], dtype=np.float64)  # text only numpy refused
    values = flat.reshape(n_frames, n_channels)
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InputFormatError(f"non-finite value {lines[data[r]].split()[c]!r} on a motion line", path, data[r] + 1)
    return values


def bvh_text(data: BvhData, precision: int = 6) -> str:
    """Serialise :class:`BvhData` as BVH text (tabs, one frame per line)."""
    children: dict[int, list[int]] = {}
    for i, j in enumerate(data.joints):
        children.setdefault(j.parent, []).append(i)
    out = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        j = data.joints[i]
        pad = "\t" * depth
        head = "End Site" if j.end_site else ("ROOT " if j.parent < 0 else "JOINT ") + j.name
        out.append(pad + head)
        out.append(pad + "{")
        out.append(pad + "\tOFFSET " + " ".join(f"{v:.{precision}f}" for v in j.offset))
        if not j.end_site:
            out.append(pad + f"\tCHANNELS {len(j.channels)} " + " ".join(j.channels))
        for c in children.get(i, []):
            emit(c, depth + 1)
        out.append(pad + "}")

    for root in children.get(-1, []):
        emit(root, 0)
    out += ["MOTION", f"Frames: {data.n_frames}", f"Frame Time: {data.frame_time:.8g}"]
    fmt = f"{{:.{precision}f}}"
    out += [" ".join(fmt.format(v) for v in row) for row in data.motion.tolist()]
    return "\n".join(out) + "\n"

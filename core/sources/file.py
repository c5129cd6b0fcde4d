"""``file://PATH[?loop=1&rate=1.0&format=auto&joint_map=MAP.toml&up=z]``: replay an MSR, BVH or skeleton-CSV
recording live (``joint_map`` and ``up`` for BVH rigs, as ``angles --joint-map / --up``)."""

from __future__ import annotations

from core.errors import InputFormatError
from core.sources.base import DEFAULT_CAPACITY, SourceError
from core.sources.replay import ClipReplaySource
from core.sources.urls import SourceAddress


def open_file_source(address: SourceAddress, capacity: int = DEFAULT_CAPACITY) -> ClipReplaySource:
    """Build (not start) the replay of the file ``address`` names.

    Options: ``loop`` (0/1, default 0), ``rate`` (speed factor, default 1),
    ``format`` (``auto``, ``msr``, ``bvh``, ``csv``; default ``auto``), and for
    BVH rigs the name matching does not know ``joint_map`` (a TOML joint map's
    path) and ``up`` (``auto``, ``y``, ``z``).

    Raises
    ------
    SourceError
        No path, a bad option, or a file that cannot be read (the reader's
        file-and-line message is kept).
    """
    from core.io.formats import FORMATS, load_skeleton

    from core.joint_roles import load_joint_map

    opts = address.options(loop=bool, rate=float, format=str, joint_map=str, up=str)
    path = address.path
    if not path:
        raise SourceError(f"{address.url}: a file source needs a path, e.g. file:///data/a01_s01_e01_skeleton3D.txt")
    fmt = opts.get("format", "auto")
    if fmt not in FORMATS:
        raise SourceError(f"{address.url}: format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    rate = opts.get("rate", 1.0)
    if not rate > 0:
        raise SourceError(f"{address.url}: rate must be positive, got {rate}")
    up = opts.get("up", "auto")
    if up not in ("auto", "y", "z"):
        raise SourceError(f"{address.url}: up must be auto, y or z, got {up!r}")
    try:
        joint_map = load_joint_map(opts["joint_map"]) if opts.get("joint_map") else None
        clip = load_skeleton(path, fmt, joint_map=joint_map, up=up)
    except InputFormatError as exc:
        raise SourceError(f"cannot replay {address.url}: {exc}") from None
    return ClipReplaySource(clip, address.url, loop=opts.get("loop", False), rate=rate, capacity=capacity)

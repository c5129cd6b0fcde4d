"""Live skeleton sources, real-time imitation (mirror) and recording.

``open_source(url)`` (:mod:`core.sources.registry`) opens ``demo://``,
``file://PATH``, ``udp://HOST:PORT``, ``osc://HOST:PORT`` or ``camera://INDEX``;
every source follows :class:`core.sources.base.SkeletonSource`. See docs/sources.md.
"""

from core.sources.base import FrameBuffer, ReceivedFrame, SkeletonSource, SourceError, SourceStats
from core.sources.registry import open_source, parse_source

__all__ = ["FrameBuffer", "ReceivedFrame", "SkeletonSource", "SourceError", "SourceStats", "open_source",
           "parse_source"]

"""Open a live skeleton source from a URL-like address.

=========================================================== ===========================================
address                                                     source
=========================================================== ===========================================
``demo://[?seconds=20&seed=0&fps=30&loop=1&rate=1]``        the built-in performer (the default)
``file://PATH[?loop=0&rate=1.0&format=auto]``               MSR / BVH / skeleton-CSV replay at its rate
``udp://HOST:PORT[?capacity=256]``                          one JSON frame per datagram (docs/sources.md)
``osc://HOST:PORT[?format=osceleton|nimate|dpkinect&...]``  OSC skeleton trackers (python-osc)
``camera://INDEX?model=PATH``                               OpenCV + MediaPipe pose landmarker
``mjpeg://HOST:PORT/PATH?model=PATH``                       a phone's HTTP MJPEG stream, the same way
=========================================================== ===========================================

A bare path (no ``scheme://``) is taken as ``file://PATH``. The source is
returned *opened* (its thread running) unless ``start=False``.
"""

from __future__ import annotations

from typing import Callable

from core.sources.base import DEFAULT_CAPACITY, SkeletonSource, SourceError
from core.sources.urls import SourceAddress

DEFAULT_SOURCE = "demo://"
SCHEMES: tuple[str, ...] = ("demo", "file", "udp", "osc", "camera", "mjpeg")


def _builder(scheme: str) -> Callable[[SourceAddress, int], SkeletonSource]:
    # Imported on use: a source's dependencies (python-osc, OpenCV) load only when it is opened.
    if scheme == "demo":
        from core.sources.demo import open_demo_source
        return open_demo_source
    if scheme == "file":
        from core.sources.file import open_file_source
        return open_file_source
    if scheme == "udp":
        from core.sources.udp_json import open_udp_source
        return open_udp_source
    if scheme == "osc":
        from core.sources.osc import open_osc_source
        return open_osc_source
    if scheme in ("camera", "mjpeg"):
        from core.sources.camera import open_camera_source
        return open_camera_source
    raise SourceError(f"unknown source scheme {scheme + '://'!r}; use one of "
                      + ", ".join(s + "://" for s in SCHEMES))


def parse_source(url: str) -> SourceAddress:
    """Split and check an address (a bare path becomes ``file://``)."""
    text = (url or DEFAULT_SOURCE).strip()
    if "://" not in text:
        text = "file://" + text
    address = SourceAddress.parse(text)
    if address.scheme not in SCHEMES:
        raise SourceError(f"unknown source scheme {address.scheme + '://'!r} in {url!r}; use one of "
                          + ", ".join(s + "://" for s in SCHEMES))
    return address


def open_source(url: str = DEFAULT_SOURCE, capacity: int = DEFAULT_CAPACITY, start: bool = True) -> SkeletonSource:
    """Open the source an address names.

    Parameters
    ----------
    url : str
        See the module table.
    capacity : int
        Frames the source buffers for its consumers.
    start : bool
        Open it (bind, start the thread) before returning.

    Raises
    ------
    SourceError
        A malformed address, an unknown scheme or option, or a source that
        cannot be opened; the message says what was expected.
    """
    address = parse_source(url)
    source = _builder(address.scheme)(address, capacity)
    if start:
        source.open()
    return source

"""A UDP receive loop shared by the JSON and OSC sources (bounded in time and memory).

One datagram is read at a time into a fixed 64 KiB buffer and handled before
the next, so memory does not grow with the input rate; whatever the kernel
cannot queue while we are busy is dropped by the kernel (not counted: we never
see it). The socket times out every 50 ms so :meth:`close` is prompt.
"""

from __future__ import annotations

import socket
import time

from core.sources.base import DEFAULT_CAPACITY, SkeletonSource, SourceError

MAX_DATAGRAM = 65536
_POLL_S = 0.05


class UdpSource(SkeletonSource):
    """Base of datagram sources: binds ``host:port`` and calls :meth:`_datagram` per packet.

    Parameters
    ----------
    url : str
    host, port : str, int
        Where to listen (port 0: any free port; :attr:`bound` says which).
    """

    def __init__(self, url: str, host: str, port: int, capacity: int = DEFAULT_CAPACITY):
        super().__init__(url, capacity)
        self.host = host
        self.port = port
        self.bound: tuple[str, int] | None = None
        self._sock: socket.socket | None = None
        self.datagrams = 0

    def _setup(self) -> None:
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            raise SourceError(f"{self.url}: cannot listen on {self.host}:{self.port} "
                              f"({exc.strerror or exc}); is another program using the port?") from None
        sock.settimeout(_POLL_S)
        self._sock = sock
        self.bound = sock.getsockname()[:2]

    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        buf = bytearray(MAX_DATAGRAM)
        view = memoryview(buf)
        while not self._stop.is_set():
            try:
                n = sock.recv_into(buf)
            except socket.timeout:
                self._idle(time.monotonic())
                continue
            except OSError:
                if self._stop.is_set():
                    return
                raise
            now = time.monotonic()
            self.datagrams += 1
            try:
                self._datagram(bytes(view[:n]), now)
            except Exception:  # noqa: BLE001 - no datagram may end the source
                self._count_malformed()

    def _teardown(self) -> None:
        if self._sock is not None:
            self._sock.close()

    def _datagram(self, data: bytes, now: float) -> None:
        raise NotImplementedError

    def _idle(self, now: float) -> None:
        """Called when no datagram came for a poll interval (assemblers flush on timeout)."""

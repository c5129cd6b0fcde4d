"""Parsing of source addresses: ``scheme://netloc/path?key=value&...``."""

from __future__ import annotations

from dataclasses import dataclass, field
from urllib.parse import parse_qsl, unquote

from core.sources.base import SourceError

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


@dataclass(frozen=True)
class SourceAddress:
    """A split source address.

    ``file://`` keeps everything between the scheme and ``?`` as the path
    (``file:///abs/a.txt`` and ``file://rel/a.txt`` both work); the other
    schemes split ``netloc`` (``HOST:PORT`` or a camera index) from ``path``.
    """

    url: str
    scheme: str
    netloc: str
    path: str
    query: dict[str, str] = field(default_factory=dict)

    @classmethod
    def parse(cls, url: str) -> "SourceAddress":
        text = url.strip()
        scheme, sep, rest = text.partition("://")
        if not sep or not scheme:
            raise SourceError(f"source {url!r} is not an address like demo://, file://PATH, udp://HOST:PORT, "
                              "osc://HOST:PORT or camera://0")
        body, _, query_text = rest.partition("?")
        query: dict[str, str] = {}
        for key, value in parse_qsl(query_text, keep_blank_values=True):
            if key in query:
                raise SourceError(f"{url}: option {key!r} given twice")
            query[key] = value
        scheme = scheme.lower()
        if scheme == "file":
            return cls(text, scheme, "", unquote(body), query)
        netloc, slash, path = body.partition("/")
        return cls(text, scheme, netloc, (slash + path) if path else "", query)

    def options(self, **kinds: type) -> dict:
        """Typed options; unknown keys or bad values raise :class:`SourceError` naming them.

        ``kinds`` maps each allowed key to ``bool``, ``int``, ``float`` or ``str``.
        """
        out: dict = {}
        for key, value in self.query.items():
            if key not in kinds:
                known = ", ".join(sorted(kinds)) or "none"
                raise SourceError(f"{self.url}: unknown option {key!r} (known: {known})")
            kind = kinds[key]
            try:
                if kind is bool:
                    low = value.strip().lower()
                    if low not in _TRUE | _FALSE:
                        raise ValueError
                    out[key] = low in _TRUE
                else:
                    out[key] = kind(value)
            except ValueError:
                raise SourceError(f"{self.url}: option {key}={value!r} is not a valid {kind.__name__}") from None
        return out

    def host_port(self, default_host: str = "127.0.0.1") -> tuple[str, int]:
        """``HOST:PORT`` of a network address (``:PORT`` alone binds ``default_host``)."""
        host, colon, port_text = self.netloc.rpartition(":")
        if not colon:
            raise SourceError(f"{self.url}: expected {self.scheme}://HOST:PORT, e.g. {self.scheme}://127.0.0.1:7000")
        host = host.strip("[]") or default_host
        try:
            port = int(port_text)
        except ValueError:
            raise SourceError(f"{self.url}: port {port_text!r} is not a number") from None
        if not 0 <= port <= 65535:
            raise SourceError(f"{self.url}: port {port} is outside 0..65535")
        if self.path not in ("", "/"):
            raise SourceError(f"{self.url}: unexpected path {self.path!r} after HOST:PORT")
        return host, port

"""``demo://[?seconds=20&seed=0&fps=30&noise=...&lost=...&glitches=1&loop=1&rate=1&script=gestures]``: the demo, live.

The synthetic puppeteer of :mod:`core.demo` played at its frame rate. As a
live source it loops by default (``loop=0`` plays it once); the other options
are those of ``core.io.formats.demo_options``. ``script=gestures`` makes the
performer play the game's scripted gesture sequence (core/game/demo_gestures.py)
instead of drumming.
"""

from __future__ import annotations

from urllib.parse import urlencode

from core.errors import InputFormatError
from core.sources.base import DEFAULT_CAPACITY, SourceError
from core.sources.replay import ClipReplaySource
from core.sources.urls import SourceAddress


def open_demo_source(address: SourceAddress, capacity: int = DEFAULT_CAPACITY) -> ClipReplaySource:
    """Build (not start) the demo performer source.

    Raises
    ------
    SourceError
        An unknown option or a bad value.
    """
    from core.demo import DemoPerformer
    from core.io.formats import demo_options

    if address.path or address.netloc:
        raise SourceError(f"{address.url}: a demo address is 'demo://' or 'demo://?seconds=20&seed=0'")
    live = {k: v for k, v in address.query.items() if k in ("loop", "rate", "script")}
    rest = {k: v for k, v in address.query.items() if k not in live}
    opts = SourceAddress(address.url, address.scheme, "", "", live).options(loop=bool, rate=float, script=str)
    try:
        kwargs = demo_options("demo://?" + urlencode(rest))
        if opts.get("script", "drum") == "gestures":
            from core.game.demo_gestures import GesturePerformer, default_script

            performer = GesturePerformer(default_script(kwargs.pop("seconds", 60.0), kwargs.get("seed", 0)),
                                         **kwargs)
        elif opts.get("script", "drum") == "drum":
            performer = DemoPerformer(**kwargs)
        else:
            raise ValueError(f"script must be 'drum' or 'gestures', got {opts['script']!r}")
    except (InputFormatError, ValueError) as exc:
        # the reason only: an InputFormatError names the address it parsed (the options rebuilt), not the user's
        raise SourceError(f"{address.url}: {getattr(exc, 'reason', exc)}") from None
    rate = opts.get("rate", 1.0)
    if not rate > 0:
        raise SourceError(f"{address.url}: rate must be positive, got {rate}")
    source = ClipReplaySource(performer.clip(), address.url, loop=opts.get("loop", True), rate=rate,
                              capacity=capacity)
    source.meta.update(performer=performer.url)
    return source

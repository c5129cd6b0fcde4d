"""Playing a show: its items one after the other, each motion with its soundtrack and speech.

:func:`prepare_show` builds everything before the first item starts (speech
synthesised and mixed into the item's soundtrack, block by block into a
temporary FLAC, never whole in memory), so nothing slow happens between items.
:func:`run_show` is a generator (one step per item, cancellable) that plays
each prepared item through :func:`~core.sound.sync.play_with_sound` and waits
for its end (motion and sound both over, or the item's ``seconds``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import UPGError
from core.playback.state import Mode
from core.sound.soundtrack import Soundtrack


class ShowError(UPGError):
    """A show cannot be played (a motion without a model, speech that failed); names the item."""


@dataclass
class PreparedItem:
    name: str
    model: Any
    sound: Soundtrack | None
    seconds: float | None
    warning: str | None = None

    @property
    def expected_s(self) -> float:
        if self.seconds is not None:
            return self.seconds
        return max(float(getattr(self.model, "duration", 0.0)), self.sound.info.duration if self.sound else 0.0)


def mix_speech(sound: Soundtrack | None, says: list, workdir: Path, label: str) -> Soundtrack:
    """The item's soundtrack with each say event's speech added at its time (or the speech alone)."""
    import soundfile as sf
    from scipy.signal import resample_poly

    from core.sound.speech import synthesise

    sr = sound.info.samplerate if sound is not None else 22050
    ch = sound.info.channels if sound is not None else 1
    clips = []
    for k, ev in enumerate(says):
        wav = synthesise(ev.text, workdir / f"{label}-say{k}.wav", voice=ev.voice)
        x, xsr = sf.read(str(wav), dtype="float32")
        if xsr != sr:
            g = math.gcd(int(sr), int(xsr))
            x = resample_poly(x, sr // g, xsr // g).astype(np.float32)
        clips.append((int(round(ev.at * sr)), x))
    total = max([sound.info.frames if sound is not None else 0] + [s + len(x) for s, x in clips])
    out = workdir / f"{label}-mixed.flac"
    blocks = sound.blocks(8192) if sound is not None else None
    with sf.SoundFile(str(out), "w", samplerate=sr, channels=ch, format="FLAC", subtype="PCM_16") as f:
        pos = 0
        while pos < total:
            block = next(blocks, None) if blocks is not None else None
            if block is None:
                block = np.zeros((min(8192, total - pos), ch), dtype=np.float32)
            else:
                block = block.copy()
            n = len(block)
            for start, x in clips:
                a, b = max(pos, start), min(pos + n, start + len(x))
                if a < b:
                    block[a - pos:b - pos] += x[a - start:b - start, None]
            f.write(np.clip(block, -1.0, 1.0))
            pos += n
    return Soundtrack.from_file(out)


def prepare_show(lib, show, workdir: Path) -> list[PreparedItem]:
    """Models, soundtracks and speech of every item; :class:`ShowError` naming the first bad item."""
    items = []
    for i, item in enumerate(show.items):
        motion = lib.get(item.motion)
        if motion.model is None:
            raise ShowError(f"show {show.name!r}, item {i + 1}: motion {item.motion!r} has no learned model "
                            "(train it first)")
        sound = lib.sounds.get(item.motion)
        warning = None if sound is not None or item.say else \
            f"motion {item.motion!r} has no soundtrack: it plays silently"
        if item.say:
            try:
                sound = mix_speech(sound, item.say, workdir, f"item{i + 1}")
            except UPGError as exc:
                raise ShowError(f"show {show.name!r}, item {i + 1} ({item.motion!r}): {exc}") from None
        items.append(PreparedItem(item.motion, motion.model, sound, item.seconds, warning))
    return items


def run_show(engine, items: list[PreparedItem], output: Any | None, clock: Callable[[], float] = time.monotonic,
             on_warning: Callable[[str], None] | None = None, envelope_mappings: list | None = None,
             cancelled: Callable[[], bool] = lambda: False, poll_s: float = 0.01) -> Iterator[tuple[int, str]]:
    """Play ``items`` in order; yields ``(index, name)`` as each starts. Stops at an e-stop or when cancelled."""
    from core.sound.sync import play_with_sound

    for i, item in enumerate(items):
        if cancelled() or engine.state.estop_latched:
            return
        if item.warning and on_warning is not None:
            on_warning(item.warning)
        fut = play_with_sound(engine, item.model, item.sound, output, loop=False, name=item.name, clock=clock,
                              on_warning=on_warning, envelope_mappings=envelope_mappings if item.sound else None)
        fut.result(10)
        yield i, item.name
        started = clock()
        while not cancelled():
            st = engine.state
            if st.estop_latched:
                return
            if item.seconds is not None and clock() - started >= item.seconds:
                break
            if st.mode == Mode.HOLD:         # motion and sound over: the engine holds (or was told to)
                break
            if st.mode != Mode.PLAY:         # stopped or mirroring from elsewhere: the show ends
                return
            time.sleep(poll_s)

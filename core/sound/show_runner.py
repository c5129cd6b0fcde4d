"""Playing a show: its items one after the other, each motion with its soundtrack and speech.

:func:`prepare_show` builds everything before the first item starts (speech
synthesised and mixed into the item's soundtrack, block by block into a
temporary FLAC, never whole in memory), so nothing slow happens between items.
:func:`run_show` is a generator (one step per item, cancellable) that plays
each prepared item through :func:`~core.sound.sync.play_with_sound` and waits
for its end (motion and sound both over, or the item's ``seconds``).

Sections between items (issue 9): an item whose motion has a loop and that
must last longer than the motion (its ``seconds``, or a soundtrack longer than
the motion) holds the loop (it keeps waving, on the sound's clock) and leaves
it in time for the outro to end when the item ends: the next item then starts
from the outro's final pose with the engine's smooth switching, not from the
middle of a wave.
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

    def sustain_until(self) -> float | None:
        """Seconds into the item at which its motion should end, when its loop must be held to get there.

        None when the motion has no loop or is long enough by itself.
        """
        if not getattr(self.model, "has_loop", False):
            return None
        duration = float(getattr(self.model, "duration", 0.0))
        want = self.seconds if self.seconds is not None else (self.sound.info.duration if self.sound else None)
        if want is None or want <= duration:
            return None
        return float(want)

    def outro_s(self) -> float:
        """What plays after a held loop is let go: from the hold point to the motion's end (0 without a loop).

        The outro, or for a loop that runs to the end, the rest after the point where the hold
        waits (:func:`core.upg.held.hold_point`: an open loop is held before its final lowering).
        """
        from core.upg.held import hold_point
        from core.upg.model import LearnedMotion

        if not isinstance(self.model, LearnedMotion):
            return 0.0
        point = hold_point(self.model)
        return 0.0 if point is None else max(0.0, float(self.model.duration) - point)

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
        try:
            model = motion.played_model()       # with the operator's trims, as the transport plays it
        except ValueError as exc:
            raise ShowError(f"show {show.name!r}, item {i + 1} ({item.motion!r}): {exc}") from None
        items.append(PreparedItem(item.motion, model, sound, item.seconds, warning))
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
        until = item.sustain_until()
        if until is not None:
            engine.hold_loop(True).result(10)
        try:
            fut = play_with_sound(engine, item.model, item.sound, output, loop=False, name=item.name, clock=clock,
                                  on_warning=on_warning, envelope_mappings=envelope_mappings if item.sound else None,
                                  warn_silent=item.warning is None)
            fut.result(10)
            yield i, item.name
            if not _wait_item(engine, item, until, clock, cancelled, poll_s):
                return
        finally:
            if until is not None:
                _release_hold(engine)


def _wait_item(engine, item: PreparedItem, until: float | None, clock, cancelled, poll_s: float) -> bool:
    """Until the item is over (True), or the show must end (False: an e-stop, a stop, another source)."""
    started = clock()
    finish_at = None if until is None else max(0.0, until - item.outro_s())
    # a held item ends with its outro; the hard limit only bounds an outro that does not end
    limit = None if item.seconds is None else item.seconds + (item.outro_s() + 1.0 if until else 0.0)
    while not cancelled():
        st = engine.state
        if st.estop_latched:
            return False
        elapsed = clock() - started
        if finish_at is not None and elapsed >= finish_at:
            engine.finish().result(10)    # leave the loop at its phase: the outro ends the item
            finish_at = None
        if limit is not None and elapsed >= limit:
            return True
        if st.mode == Mode.HOLD:         # motion and sound over: the engine holds (or was told to)
            return True
        if st.mode != Mode.PLAY:         # stopped or mirroring from elsewhere: the show ends
            return False
        time.sleep(poll_s)
    return False


def _release_hold(engine) -> None:
    """The show's hold request must not outlive its item (the next play by hand would hold its loop)."""
    try:
        engine.hold_loop(False).result(10)
    except Exception:  # noqa: BLE001 - an engine already shut down or latched: nothing is held
        pass

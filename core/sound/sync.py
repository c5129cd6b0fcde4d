"""A motion that follows its soundtrack: the player the engine steps while a sound plays.

:class:`SoundtrackPlayer` wraps the motion's own player (a
:class:`~core.upg.player.MotionPlayer`). The engine steps it once per tick
like any player (``step(dt)``); it ignores the engine's ``dt`` while the sound
plays and advances the motion to the audio clock's position instead, so the
motion runs on the sound card's clock, not on the engine's: the two drift apart
by up to 100 ppm (30 ms over five minutes) otherwise. Start: the first step
starts the sound and the motion holds its first pose until the output reports
the first frame heard, so both start together. After the sound's end (or if
the output fails: a warning, then) the motion goes on on the engine's clock.

Tempo policy: while a soundtrack plays, a tempo other than 1 is **refused**
with a message (:class:`~core.playback.commands.PlaybackError` through the
engine command's future). Resampling the sound would change its pitch, or
need a time-stretcher, in the middle of a show; refusing is the predictable
choice. Once the sound has ended, tempo works as usual.

The engine tells a player it is switched out (another motion, stop, e-stop)
by calling its ``release()``: the sound stops then, from the engine thread,
without blocking.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.playback.commands import PlaybackError
from core.sound.soundtrack import Soundtrack

log = logging.getLogger(__name__)
#: How long the motion waits for the output's first anchor before it goes on without the sound.
START_TIMEOUT_S = 1.0


class SoundtrackPlayer:
    """Steps ``player`` on the audio clock of ``output`` playing ``sound``.

    Parameters
    ----------
    player : object
        The motion's player (``step(dt) -> (n_joints,)``, ``finished``, optional setters).
    sound : Soundtrack or None
        None: no soundtrack (none, or missing); it plays on the engine's clock (a warning says so).
    output : AudioOutput or None
        Where the sound is played (:class:`~core.sound.outputs.WavFileOutput`, PortAudio).
    clock : callable
        Host time (``time.monotonic``, the clock the output anchors on; a simulated one in tests).
    on_warning : callable ``(str) -> None``, optional
        Told when the sound cannot play (missing, output failed); default: the log.
    envelopes : list of (joint index, EnvelopeMapping, times (n,), levels (n,)), optional
        Audio-driven joints (:func:`core.sound.envelope.precompute_envelope`): the
        joint's target is the mapping's angle of the level at the motion's
        sound position (silence after the sound's end), in place of the motion's.
    warn_silent : bool
        Warn when ``sound`` is None (default); False where the caller has warned already.
    """

    def __init__(self, player: Any, sound: Soundtrack | None, output: Any | None,
                 clock: Callable[[], float] = time.monotonic, on_warning: Callable[[str], None] | None = None,
                 envelopes: list | None = None, warn_silent: bool = True):
        self.player = player
        self.envelopes = list(envelopes or [])
        self.sound = sound
        self.output = output
        self.clock = clock
        self._warn = on_warning or log.warning
        self.motion_elapsed = 0.0     # seconds fed to the motion's player (unwrapped over loops)
        self.following = False        # True while the motion runs on the audio clock
        self._started_at: float | None = None
        self._audio_clock = None
        self._released = False
        self.warnings: list[str] = []
        if sound is None:
            if warn_silent:   # False where the caller has said it already, naming the motion (shows)
                self._warning("no soundtrack: the motion plays silently")
        elif output is None:
            self._warning("no audio output: playing the motion without its soundtrack")

    def _warning(self, text: str) -> None:
        self.warnings.append(text)
        try:
            self._warn(text)
        except Exception:  # noqa: BLE001 - a broken warning sink must not stop the motion
            pass

    # --- the player protocol ---------------------------------------------------------------
    @property
    def finished(self) -> bool:
        """The motion has ended (play once) and so has its sound: the engine may switch it out."""
        return bool(getattr(self.player, "finished", False)) and not self.following

    @property
    def time(self) -> float:
        return float(getattr(self.player, "time", self.motion_elapsed))

    # Sections (issue 9): holding and finishing act on the motion's player; the audio clock
    # still advances it, so a held loop keeps waving in time with the sound.
    @property
    def section(self) -> str | None:
        return getattr(self.player, "section", None)

    @property
    def holding(self) -> bool:
        return bool(getattr(self.player, "holding", False))

    def hold_loop(self, on: bool = True) -> None:
        if hasattr(self.player, "hold_loop"):
            self.player.hold_loop(on)

    def finish(self) -> None:
        if hasattr(self.player, "finish"):
            self.player.finish()

    def step(self, dt: float) -> np.ndarray:
        """Advance the motion to where the sound is (or by ``dt`` without a sound); targets (n_joints,)."""
        now = self.clock()
        if self._started_at is None:
            self._started_at = now
            self._start_sound()
        advance = dt
        if self.following:
            pos = self._audio_clock.position(now)
            if pos is None:
                if now - self._started_at > START_TIMEOUT_S:
                    self._give_up(f"the audio output {self.output.name} did not start within "
                                  f"{START_TIMEOUT_S:g} s: playing on without the sound")
                else:
                    advance = 0.0                       # hold the first pose until the first frame is heard
            elif self.output.done:
                self.following = False                  # the sound ended: the engine's clock from here on
                if self.output.error:
                    self._warning(f"the soundtrack stopped: {self.output.error}")
                advance = max(0.0, pos - self.motion_elapsed)
            else:
                advance = max(0.0, pos - self.motion_elapsed)
        self.motion_elapsed += advance
        out = self.player.step(advance)
        if self.envelopes:
            out = np.array(out, dtype=np.float64)
            for j, mapping, times, levels in self.envelopes:
                level = np.interp(self.motion_elapsed, times, levels, left=0.0, right=0.0) if len(times) else 0.0
                out[j] = float(mapping.angle(level))
        return out

    def _start_sound(self) -> None:
        if self.sound is None or self.output is None:
            return
        try:
            self._audio_clock = self.output.start(self.sound)
            self.following = True
        except Exception as exc:  # noqa: BLE001 - no sound card mid-show: the motion goes on
            self._warning(f"the soundtrack cannot play on {getattr(self.output, 'name', 'the output')}: {exc}")

    def _give_up(self, why: str) -> None:
        self.following = False
        self._warning(why)
        try:
            self.output.stop()
        except Exception:  # noqa: BLE001
            pass

    def release(self) -> None:
        """The engine switched to another source (or latched the e-stop): stop the sound (never blocks)."""
        if self._released:
            return
        self._released = True
        self.following = False
        if self.output is not None:
            try:
                self.output.stop()
            except Exception as exc:  # noqa: BLE001
                self._warning(f"stopping the soundtrack failed: {exc}")

    # --- modulation ----------------------------------------------------------------------------
    def set_tempo(self, k: float, *args, **kwargs) -> None:
        """Refused (k != 1) while the sound plays: see the module docstring."""
        if (self.following or (self._started_at is None and self.sound is not None and self.output is not None)) \
                and float(k) != 1.0:
            raise PlaybackError(f"tempo {k:g} refused: the motion follows its soundtrack (tempo changes while a "
                                "sound plays are refused, docs/sound.md); set the tempo to 1, or stop the sound")
        setter = getattr(self.player, "set_tempo", None)
        if setter is not None:
            setter(k, *args, **kwargs)

    def set_amplitude(self, k: float) -> None:
        setter = getattr(self.player, "set_amplitude", None)
        if setter is not None:
            setter(k)

    def set_offset(self, offset) -> None:
        setter = getattr(self.player, "set_offset", None)
        if setter is not None:
            setter(offset)


def play_with_sound(engine: Any, motion: Any, sound: Soundtrack | None, output: Any | None, loop: bool = True,
                    name: str | None = None, clock: Callable[[], float] = time.monotonic,
                    on_warning: Callable[[str], None] | None = None, envelope_mappings: list | None = None,
                    warn_silent: bool = True):
    """``engine.play`` a learned motion with its soundtrack (sound None: silently, with a warning
    unless ``warn_silent`` is False).

    The motion's player (and the envelopes of ``envelope_mappings``, a list of
    :class:`~core.sound.envelope.EnvelopeMapping`) are built here, in the
    caller's thread, as ``engine.play`` does; returns the engine command's future.
    """
    from core.playback.engine import default_player_factory
    from core.sound.envelope import EnvelopeError, precompute_envelope

    envelopes = []
    for mapping in envelope_mappings or []:
        if mapping.joint not in engine.profile.joint_names:
            raise EnvelopeError(f"envelope mapping: {mapping.joint!r} is not a joint of robot "
                                f"{engine.profile.name!r}")
        if sound is not None:
            times, levels = precompute_envelope(sound, mapping)
            envelopes.append((list(engine.profile.joint_names).index(mapping.joint), mapping, times, levels))
    factory = getattr(engine, "_player_factory", default_player_factory)
    player = SoundtrackPlayer(factory(motion, engine.profile, loop), sound, output, clock, on_warning, envelopes,
                              warn_silent=warn_silent)
    label = name or (getattr(motion, "meta", {}) or {}).get("name") or "motion"
    return engine.play(player, loop=loop, name=label)

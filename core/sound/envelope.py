"""Audio-driven joints: a sound's envelope mapped onto a joint (the animatronic "talking" channel).

The envelope is the RMS of the band-passed signal (default 200-4000 Hz, the
voice band; a 4th-order Butterworth from scipy, its state carried across
blocks) over hops of ``hop_s`` (10 ms), smoothed by a one-pole follower with
separate attack and release times (the level rises in ``attack_s`` and falls
in ``release_s``: a jaw opens on a syllable at once and closes gently).
:class:`EnvelopeMapping` turns it into degrees: ``offset + gain * level``,
clipped to the mapping's limits (and, as every target, to the joint's limits
and speed by the safety layer afterwards: a mapping can never exceed those).

Files: :func:`precompute_envelope` once, then
:class:`~core.sound.sync.SoundtrackPlayer` looks the level up on the audio
clock (``envelopes=``). Live (microphone, stream): :class:`LiveEnvelope`
puts each block's angle into a :class:`~core.playback.targets.LiveTargets`
box the engine mirrors (other joints NaN: held), with the block's time, so the
engine's watchdog guards it like any live source.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.errors import UPGError


class EnvelopeError(UPGError):
    """An envelope or mapping setting is invalid; the message names it."""


@dataclass(frozen=True)
class EnvelopeMapping:
    """Level (0..1 RMS of full scale) -> degrees for one joint.

    Parameters
    ----------
    joint : str
        Robot joint name (``head_tilt`` for a nod on the Bioloid, ``jaw`` on a profile that has one).
    gain_deg : float
        Degrees per unit of level (a level of 0.1, loud speech, times 200 = 20 degrees).
    offset_deg : float
        Angle at silence.
    min_deg, max_deg : float
        Limits of this channel (inside the joint's own).
    band_hz : (float, float)
        Band-pass edges.
    attack_s, release_s : float
        Follower time constants.
    """

    joint: str
    gain_deg: float = 200.0
    offset_deg: float = 0.0
    min_deg: float = -30.0
    max_deg: float = 30.0
    band_hz: tuple[float, float] = (200.0, 4000.0)
    attack_s: float = 0.01
    release_s: float = 0.12

    def __post_init__(self):
        for name in ("gain_deg", "offset_deg", "min_deg", "max_deg", "attack_s", "release_s"):
            if not math.isfinite(getattr(self, name)):
                raise EnvelopeError(f"envelope mapping for {self.joint!r}: {name} must be finite")
        if self.min_deg > self.max_deg:
            raise EnvelopeError(f"envelope mapping for {self.joint!r}: min_deg {self.min_deg} > max_deg {self.max_deg}")
        if self.attack_s < 0 or self.release_s < 0:
            raise EnvelopeError(f"envelope mapping for {self.joint!r}: attack_s and release_s must be >= 0")
        lo, hi = self.band_hz
        if not (0 < lo < hi):
            raise EnvelopeError(f"envelope mapping for {self.joint!r}: band {self.band_hz} must be 0 < low < high")

    def angle(self, level: np.ndarray | float) -> np.ndarray | float:
        """Degrees for ``level`` (any shape)."""
        return np.clip(self.offset_deg + self.gain_deg * np.asarray(level, dtype=np.float64),
                       self.min_deg, self.max_deg)


class EnvelopeFollower:
    """Streaming band-limited RMS with attack/release, one value per hop.

    Parameters
    ----------
    samplerate : int
    mapping : EnvelopeMapping
        Band and time constants are taken from it.
    hop_s : float
        Seconds per envelope value.
    """

    def __init__(self, samplerate: int, mapping: EnvelopeMapping, hop_s: float = 0.01):
        from scipy.signal import butter, sosfilt_zi

        self.samplerate = int(samplerate)
        lo, hi = mapping.band_hz
        hi = min(hi, 0.45 * self.samplerate)
        if not lo < hi:
            raise EnvelopeError(f"band {mapping.band_hz} Hz does not fit a {self.samplerate} Hz signal")
        self._sos = butter(4, [lo, hi], btype="bandpass", fs=self.samplerate, output="sos")
        self._zi = sosfilt_zi(self._sos) * 0.0
        self.hop = max(1, int(round(hop_s * self.samplerate)))
        hop_dt = self.hop / self.samplerate
        self._a_up = 1.0 - math.exp(-hop_dt / mapping.attack_s) if mapping.attack_s > 0 else 1.0
        self._a_down = 1.0 - math.exp(-hop_dt / mapping.release_s) if mapping.release_s > 0 else 1.0
        self._pending = np.zeros(0)
        self.level = 0.0

    def process(self, block: np.ndarray) -> np.ndarray:
        """Feed mono samples; returns the envelope values of the hops completed, shape (n_hops,)."""
        from scipy.signal import sosfilt

        y, self._zi = sosfilt(self._sos, np.asarray(block, dtype=np.float64).reshape(-1), zi=self._zi)
        y = np.concatenate([self._pending, y])
        n = len(y) // self.hop
        self._pending = y[n * self.hop:]
        if n == 0:
            return np.zeros(0)
        rms = np.sqrt(np.mean(y[: n * self.hop].reshape(n, self.hop) ** 2, axis=1))
        out = np.empty(n)
        level = self.level
        for i, r in enumerate(rms):          # n is a block's hops (a few): the loop is cheap
            level += (self._a_up if r > level else self._a_down) * (r - level)
            out[i] = level
        self.level = level
        return out


def precompute_envelope(sound, mapping: EnvelopeMapping, hop_s: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Envelope of a whole soundtrack, decoded block by block: (times (n,), levels (n,)).

    ``times[i]`` is the end of hop ``i`` (s from the sound's start); channels are averaged.
    """
    follower = EnvelopeFollower(sound.info.samplerate, mapping, hop_s)
    levels = [follower.process(b.mean(axis=1)) for b in sound.blocks()]
    env = np.concatenate(levels) if levels else np.zeros(0)
    times = (np.arange(len(env)) + 1) * follower.hop / sound.info.samplerate
    return times, env


class LiveEnvelope:
    """Live input blocks -> a joint's angle in a ``LiveTargets`` box (the engine mirrors it).

    Parameters
    ----------
    live : LiveTargets
        The box the engine mirrors (``engine.mirror(live)``).
    joint_index : int
        Position of the mapping's joint in the robot profile.
    mapping : EnvelopeMapping
    samplerate : int
        The input's rate.
    on_put : callable, optional
        Called after each put (``engine.notify_arrival``: tick now, as mirroring does).
    """

    def __init__(self, live, joint_index: int, mapping: EnvelopeMapping, samplerate: int,
                 on_put: Callable[[], None] | None = None, hop_s: float = 0.01):
        self.live = live
        self.joint_index = int(joint_index)
        self.mapping = mapping
        self.follower = EnvelopeFollower(samplerate, mapping, hop_s)
        self._pose = np.full(live.n_joints, np.nan)
        self._on_put = on_put
        self.puts = 0

    @classmethod
    def for_profile(cls, live, profile, mapping: EnvelopeMapping, samplerate: int, **kw) -> "LiveEnvelope":
        if mapping.joint not in profile.joint_names:
            raise EnvelopeError(f"envelope mapping: {mapping.joint!r} is not a joint of robot {profile.name!r} "
                                f"(joints: {', '.join(profile.joint_names)})")
        return cls(live, list(profile.joint_names).index(mapping.joint), mapping, samplerate, **kw)

    def listener(self, block: np.ndarray, t_end: float) -> None:
        """The input's callback: the newest hop's angle, stamped with the block's capture time."""
        levels = self.follower.process(block)
        if len(levels) == 0:
            return
        pose = self._pose.copy()
        pose[self.joint_index] = float(self.mapping.angle(levels[-1]))
        self.live.put(pose, timestamp=t_end if t_end is not None else time.monotonic())
        self.puts += 1
        if self._on_put is not None:
            self._on_put()

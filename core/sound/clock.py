"""The audio clock: how far into a sound the listener is, on the host's clock.

An output reports *anchors* from its audio thread: "frame N of the sound
reaches the DAC at host time T" (PortAudio's ``outputBufferDacTime`` mapped to
``time.monotonic``; the WAV output's model of a device). Between anchors the
position advances at the host clock's rate; it never goes back (a late
anchor only slows the next readings, it never makes the motion jump back),
and it stops :data:`STALL_BLOCKS` blocks after the last anchor (an output that
stops delivering holds the motion rather than letting it run ahead of the
sound). The device's sample clock drifts against the host's (sound-card
crystals are good to about 100 ppm: 30 ms over a 5 minute show); following the
anchors keeps the motion on the device's clock.
"""

from __future__ import annotations

import threading

#: Extrapolate at most this many blocks past the last anchor.
STALL_BLOCKS = 2.0


class AudioClock:
    """Sound position (s) at a host time, from the anchors an output reports.

    Parameters
    ----------
    samplerate : int
        Frames per second of the sound.
    block_frames : int
        Frames per output block (bounds the extrapolation past the last anchor).
    """

    def __init__(self, samplerate: int, block_frames: int):
        self.samplerate = int(samplerate)
        self.block_s = block_frames / self.samplerate
        self._anchor: tuple[int, float] | None = None   # (frames, host time): one reference, any thread
        self._last = 0.0
        self._lock = threading.Lock()
        self.anchors = 0

    def anchor(self, frames_at_dac: int, host_time: float) -> None:
        """Audio thread: frame ``frames_at_dac`` of the sound is heard at ``host_time``."""
        self._anchor = (int(frames_at_dac), float(host_time))
        self.anchors += 1

    @property
    def started(self) -> bool:
        """True once the output has reported an anchor (the sound is under way)."""
        return self._anchor is not None

    def position(self, now: float) -> float | None:
        """Seconds of the sound heard at host time ``now``; None before the first anchor."""
        a = self._anchor
        if a is None:
            return None
        frames, at = a
        ahead = min(now - at, STALL_BLOCKS * self.block_s)
        pos = frames / self.samplerate + ahead
        with self._lock:   # the engine thread and a GUI may both read: keep one monotonic sequence
            if pos < self._last:
                pos = self._last
            self._last = pos
        return max(pos, 0.0)

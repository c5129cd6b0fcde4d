"""The microphone beside a skeleton take: an audio input recorded on the take's clock.

Every audio input stamps each block with the host time (``time.monotonic``)
of its last sample, and every skeleton source stamps each frame with its
arrival time on the same clock, so the sound is aligned to the take by time
alone: :meth:`AudioTake.finish` drops the samples captured before the take's
first frame (or puts silence before the first block, if the sound started
later) and cuts the sound at the take's end (padding with silence if the
input stopped first). The offset it applied is kept (``offset_s``) for the
record.

The blocks go to a temporary WAV file as they come (a long take is never held
in memory); the aligned soundtrack is copied from it block by block.
"""

from __future__ import annotations

import tempfile
import threading
from pathlib import Path

import numpy as np

from core.sound.soundtrack import SoundError, Soundtrack

#: Frames copied at a time when aligning.
COPY_BLOCK = 16384
#: How long an input keeps running after a take's last frame before it is stopped: the blocks
#: holding the take's last moments are still on their way (a block or two of input latency).
AUDIO_LINGER_S = 0.15


class AudioTake:
    """Collect an input's blocks while a take is recorded.

    Parameters
    ----------
    samplerate : int
        The input's rate (its blocks are mono float32).
    workdir : path, optional
        Folder for the temporary files (default: the system's).

    Use ``input.add_listener(take.listener)`` before the input starts, then
    :meth:`finish` with the take's first-frame time and duration.
    """

    def __init__(self, samplerate: int, workdir: str | Path | None = None):
        import soundfile

        self.samplerate = int(samplerate)
        self._dir = tempfile.TemporaryDirectory(prefix="upg-take-audio-", dir=workdir)
        self._raw_path = Path(self._dir.name) / "raw.wav"
        self._raw = soundfile.SoundFile(str(self._raw_path), "w", samplerate=self.samplerate, channels=1,
                                        subtype="PCM_16")
        self._lock = threading.Lock()
        self.first_sample_time: float | None = None   # host time of the first sample written
        self.frames = 0
        self.offset_s = 0.0
        self.padded_s = 0.0            # silence put at the end (the input stopped before the take)
        self._closed = False

    def listener(self, block: np.ndarray, t_end: float) -> None:
        """An input's listener: ``block`` mono float32, ``t_end`` host time of its last sample."""
        with self._lock:
            if self._closed:
                return
            if self.first_sample_time is None:
                self.first_sample_time = float(t_end) - len(block) / self.samplerate
            self._raw.write(np.asarray(block, dtype=np.float32))
            self.frames += len(block)

    def finish(self, t0: float, duration: float, out: str | Path | None = None) -> Soundtrack:
        """Stop collecting; the sound aligned to a take starting at host time ``t0``, ``duration`` s long.

        Parameters
        ----------
        t0 : float
            Host time (``time.monotonic``) of the take's first frame.
        duration : float
            The take's length (s).
        out : path, optional
            Where the aligned WAV goes (default: inside this take's temporary folder).

        Raises
        ------
        SoundError
            Nothing was heard (the input gave no block).
        """
        import soundfile

        with self._lock:
            self._closed = True
            self._raw.close()
        if self.first_sample_time is None or self.frames == 0:
            raise SoundError("the audio input gave no sound while the take was recorded")
        sr = self.samplerate
        skip = int(round((t0 - self.first_sample_time) * sr))    # > 0: samples before the take's start
        self.offset_s = skip / sr
        total = max(1, int(round(duration * sr)))
        path = Path(out) if out is not None else Path(self._dir.name) / "take.wav"
        with soundfile.SoundFile(str(self._raw_path)) as raw, \
                soundfile.SoundFile(str(path), "w", samplerate=sr, channels=1, subtype="PCM_16") as dst:
            written = 0
            if skip < 0:                                    # the sound began after the first frame
                pad = min(-skip, total)
                dst.write(np.zeros(pad, dtype=np.float32))
                written = pad
            else:
                raw.seek(min(skip, raw.frames))
            while written < total:
                block = raw.read(min(COPY_BLOCK, total - written), dtype="float32")
                if len(block) == 0:
                    break
                dst.write(block)
                written += len(block)
            self.padded_s = (total - written) / sr
            if written < total:                             # the input ended before the take did
                dst.write(np.zeros(total - written, dtype=np.float32))
        return Soundtrack.from_file(path)

    def close(self) -> None:
        """Remove the temporary files (a soundtrack made by :meth:`finish` holds its own bytes)."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._raw.close()
        self._dir.cleanup()


__all__ = ["AUDIO_LINGER_S", "AudioTake"]

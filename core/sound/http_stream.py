"""A live audio input from a WAV stream over HTTP: the phone head's microphone.

Phone "IP webcam" apps serve their microphone as an endless 16-bit PCM WAV
over HTTP (a RIFF header whose sizes are 0 or 0xFFFFFFFF, then samples for as
long as the connection lasts). :class:`HttpWavInput` parses the header
(RIFF/WAVE, the ``fmt`` chunk: PCM 16-bit, any rate and channels; other chunks
skipped) and hands blocks to its listeners as they arrive, stamped with their
arrival time. The standard library's ``urllib`` does the HTTP; nothing else
is needed for an uncompressed stream, and libsndfile cannot read from a
socket that is not seekable.
"""

from __future__ import annotations

import struct
import threading
import time
import urllib.error
import urllib.request

import numpy as np

from core.sound.inputs import _Input
from core.sound.soundtrack import SoundError

_MAX_SKIP = 1 << 20     # at most this much of chunks before "data" (a header that never ends is refused)


class HttpWavInput(_Input):
    """Blocks from ``url`` (``http://PHONE:8080/audio.wav``).

    Parameters
    ----------
    url : str
    block_frames : int, optional
        Frames per block (default 20 ms).
    timeout_s : float
        Connect and read timeout: a stream silent for longer ends the input (``error`` says so).
    """

    def __init__(self, url: str, block_frames: int | None = None, timeout_s: float = 5.0):
        super().__init__()
        if not url.startswith(("http://", "https://")):
            raise SoundError(f"{url}: not an http:// or https:// address")
        self.url = url
        self.name = url
        self.timeout_s = float(timeout_s)
        self._want_block = block_frames
        self._resp = None
        self.ended = threading.Event()

    def open(self) -> "HttpWavInput":
        """Connect and read the header (sets ``samplerate``, ``channels``); :class:`SoundError` naming the URL."""
        try:
            self._resp = urllib.request.urlopen(self.url, timeout=self.timeout_s)
        except (urllib.error.URLError, OSError, ValueError) as exc:
            raise SoundError(f"{self.url}: cannot connect ({getattr(exc, 'reason', exc)})") from None
        head = self._read_exact(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            raise SoundError(f"{self.url}: not a WAV stream (first bytes {head[:12]!r})")
        fmt = None
        skipped = 0
        while True:
            chunk = self._read_exact(8)
            if len(chunk) < 8:
                raise SoundError(f"{self.url}: the WAV header ends before its data")
            cid, size = chunk[:4], struct.unpack("<I", chunk[4:])[0]
            if cid == b"fmt ":
                body = self._read_exact(size + (size & 1))
                tag, ch, rate, _br, _align, bits = struct.unpack("<HHIIHH", body[:16])
                if tag not in (1, 0xFFFE) or bits != 16 or ch < 1 or rate <= 0:
                    raise SoundError(f"{self.url}: WAV stream of format {tag}, {bits} bits; 16-bit PCM is read")
                fmt = (ch, rate)
            elif cid == b"data":
                break
            else:
                skipped += size
                if skipped > _MAX_SKIP:
                    raise SoundError(f"{self.url}: more than {_MAX_SKIP} bytes of header chunks")
                self._read_exact(size + (size & 1))
        if fmt is None:
            raise SoundError(f"{self.url}: WAV stream without a 'fmt ' chunk")
        self.channels, self.samplerate = fmt
        self.block_frames = int(self._want_block or self.samplerate // 50)
        return self

    def _read_exact(self, n: int) -> bytes:
        out = b""
        while len(out) < n:
            part = self._resp.read(n - len(out))
            if not part:
                break
            out += part
        return out

    def start(self) -> "HttpWavInput":
        if self._resp is None:
            self.open()
        self._thread = threading.Thread(target=self._run, name="http-wav-input", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        nbytes = self.block_frames * self.channels * 2
        try:
            while not self._stop.is_set():
                data = self._read_exact(nbytes)
                usable = len(data) - len(data) % (2 * self.channels)
                if usable:
                    block = np.frombuffer(data[:usable], dtype="<i2").reshape(-1, self.channels)
                    self._emit(block.astype(np.float32) / 32768.0, time.monotonic())
                if len(data) < nbytes:
                    return                              # the stream ended
        except (OSError, ValueError) as exc:
            self.error = f"{self.url}: the stream stopped ({exc})"
        finally:
            self.ended.set()
            try:
                self._resp.close()
            except Exception:  # noqa: BLE001
                pass

    def stop(self) -> None:
        super().stop()

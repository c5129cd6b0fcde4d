"""A live audio input from a WAV stream over HTTP: the phone head's microphone.

Phone "IP webcam" apps serve their microphone as an endless 16-bit PCM WAV
over HTTP (a RIFF header whose sizes are 0 or 0xFFFFFFFF, then samples for as
long as the connection lasts). :class:`HttpWavInput` parses the header
(RIFF/WAVE, the ``fmt`` chunk: PCM 16-bit, any rate and channels; other chunks
skipped; at most ``_MAX_SKIP`` bytes of chunks before the samples; every problem,
a stall included, a :class:`SoundError` naming the URL) and hands blocks to its listeners as they arrive, stamped with their
arrival time. The standard library's ``urllib`` does the HTTP; nothing else
is needed for an uncompressed stream, and libsndfile cannot read from a
socket that is not seekable.
"""

from __future__ import annotations

import http.client
import struct
import threading
import time
import urllib.error
import urllib.request

import numpy as np

from core.sound.inputs import _Input
from core.sound.soundtrack import SoundError

_MAX_SKIP = 1 << 20     # at most this much of chunks before "data", "fmt " included (a header that never ends is refused)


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
            reason = getattr(exc, "reason", exc)
            if isinstance(reason, TimeoutError):
                raise SoundError(f"{self.url}: cannot connect (no answer within {self.timeout_s:g} s)") from None
            raise SoundError(f"{self.url}: cannot connect ({reason})") from None
        try:
            self.channels, self.samplerate = self._read_header()
        except BaseException:
            self._resp.close()      # a refused stream is not left open (the phone serves few clients)
            raise
        self.block_frames = max(1, int(self._want_block or self.samplerate // 50))   # 0 would never advance
        return self

    def _read_header(self) -> tuple[int, int]:
        """(channels, samplerate) from the RIFF header, up to the ``data`` chunk's samples."""
        try:
            return self._parse_header()
        except TimeoutError:
            raise SoundError(f"{self.url}: no data for {self.timeout_s:g} s while reading the WAV header "
                             f"(timed out)") from None
        except (OSError, ValueError, http.client.HTTPException) as exc:   # a reset connection, a cut chunk
            raise SoundError(f"{self.url}: the stream stopped in the WAV header ({exc})") from None

    def _parse_header(self) -> tuple[int, int]:
        head = self._read_exact(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            raise SoundError(f"{self.url}: not a WAV stream (first bytes {head[:12]!r})")
        fmt = None
        budget = _MAX_SKIP             # for every chunk before "data", "fmt " included: a header must end
        while True:
            chunk = self._read_exact(8)
            if len(chunk) < 8:
                raise SoundError(f"{self.url}: the WAV header ends before its data")
            cid, size = chunk[:4], struct.unpack("<I", chunk[4:])[0]
            if cid == b"data":
                break
            padded = size + (size & 1)
            if padded > budget:
                raise SoundError(f"{self.url}: more than {_MAX_SKIP} bytes of header chunks "
                                 f"(chunk {cid!r} of {size} bytes)")
            budget -= padded
            if cid == b"fmt ":
                fmt = self._parse_fmt(self._read_exact(padded), size)
            elif self._skip(padded) < padded:
                raise SoundError(f"{self.url}: the WAV header ends in its {cid!r} chunk")
        if fmt is None:
            raise SoundError(f"{self.url}: WAV stream without a 'fmt ' chunk before its data")
        return fmt

    def _parse_fmt(self, body: bytes, size: int) -> tuple[int, int]:
        """(channels, samplerate) from a ``fmt `` chunk's body; each problem said for what it is."""
        if size < 16:
            raise SoundError(f"{self.url}: the WAV 'fmt ' chunk has {size} bytes, 16 at least are needed")
        if len(body) < size:
            raise SoundError(f"{self.url}: the WAV header ends in its 'fmt ' chunk")
        tag, ch, rate, _br, _align, bits = struct.unpack("<HHIIHH", body[:16])
        if tag not in (1, 0xFFFE) or bits != 16:
            raise SoundError(f"{self.url}: WAV stream of format {tag}, {bits} bits; 16-bit PCM is read")
        if ch < 1:
            raise SoundError(f"{self.url}: the WAV stream has 0 channels")
        if rate <= 0:
            raise SoundError(f"{self.url}: the WAV stream's sample rate is 0 Hz")
        return ch, rate

    def _read_exact(self, n: int) -> bytes:
        """Up to ``n`` bytes (fewer only at the stream's end); pieces joined once, not copied at each read."""
        parts: list[bytes] = []
        got = 0
        while got < n:
            part = self._resp.read(n - got)
            if not part:
                break
            parts.append(part)
            got += len(part)
        return b"".join(parts)

    def _skip(self, n: int) -> int:
        """Read and drop ``n`` bytes, in pieces (a skipped chunk is never held whole); the count read."""
        done = 0
        while done < n:
            part = self._resp.read(min(n - done, 1 << 16))
            if not part:
                break
            done += len(part)
        return done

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
        except TimeoutError:
            self.error = f"{self.url}: the stream stopped (no data for {self.timeout_s:g} s)"
        except (OSError, ValueError, http.client.HTTPException) as exc:
            self.error = f"{self.url}: the stream stopped ({exc})"
        finally:
            self.ended.set()
            try:
                self._resp.close()
            except Exception:  # noqa: BLE001
                pass

    def stop(self) -> None:
        super().stop()

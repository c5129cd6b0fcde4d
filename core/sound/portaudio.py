"""The sound card output: PortAudio through ``sounddevice``, with a device selector.

A decoder thread reads the soundtrack block by block into a bounded queue; the
PortAudio callback (a real-time thread: it never decodes, allocates little and
never blocks) copies the next block out and reports the anchor "frame N is
heard at host time T" from ``time_info.outputBufferDacTime`` (the stream's
estimate of when the first frame of this buffer reaches the DAC), mapped onto
``time.monotonic`` by its distance from ``time_info.currentTime``. An underrun
(the decoder late) plays silence and does not advance the sound, so the clock
and the motion wait for it.

Devices: ``--audio portaudio`` uses PortAudio's default output,
``portaudio:N`` device index N, ``portaudio:NAME`` the device whose name
contains NAME (``python -m core show --list-devices`` lists them).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

import numpy as np

from core.sound.clock import AudioClock
from core.sound.outputs import BLOCK_FRAMES, list_devices
from core.sound.soundtrack import SoundError, Soundtrack


def resolve_device(spec: str | int | None) -> int | None:
    """A device index for ``spec`` (None: the default); :class:`SoundError` listing the devices if none fits."""
    devices = list_devices()
    if not devices:
        raise SoundError("no sound output device found (PortAudio lists none); use --audio wav:FILE instead")
    if spec is None or spec == "":
        return None
    text = str(spec)
    if text.isdigit():
        idx = int(text)
        if any(d["index"] == idx for d in devices):
            return idx
    else:
        hits = [d for d in devices if text.lower() in d["name"].lower()]
        if len(hits) == 1:
            return hits[0]["index"]
        if len(hits) > 1:
            raise SoundError(f"audio device {text!r} is ambiguous: " + "; ".join(f"{d['index']}: {d['name']}"
                                                                              for d in hits))
    have = "; ".join(f"{d['index']}: {d['name']} ({d['hostapi']})" for d in devices)
    raise SoundError(f"no audio output device {text!r} (outputs: {have})")


class PortAudioOutput:
    """Plays a soundtrack on a sound card.

    Parameters
    ----------
    device : int, str or None
        Index, part of the name, or None for PortAudio's default output.
    block_frames : int
        Frames per callback.
    queue_blocks : int
        Decoded blocks kept ready for the callback.
    host_clock : callable
        Host time the anchors are given on (``time.monotonic``, the engine's clock).
    """

    def __init__(self, device: int | str | None = None, block_frames: int = BLOCK_FRAMES, queue_blocks: int = 16,
                 host_clock: Callable[[], float] = time.monotonic):
        self.device_spec = device
        self.name = "portaudio" if device is None else f"portaudio:{device}"
        self.block_frames = int(block_frames)
        self.queue_blocks = int(queue_blocks)
        self.host_clock = host_clock
        self.clock: AudioClock | None = None
        self.error: str | None = None
        self.underruns = 0
        self._stream = None
        self._stop = threading.Event()
        self._done = threading.Event()
        self._done.set()

    def start(self, sound: Soundtrack) -> AudioClock:
        """Open the device and start playing (returns at once); :class:`SoundError` if the device fails."""
        import sounddevice as sd

        self.close()
        device = resolve_device(self.device_spec)
        info = sound.info
        self.clock = AudioClock(info.samplerate, self.block_frames)
        self._queue: queue.Queue = queue.Queue(maxsize=self.queue_blocks)
        self._pending = np.zeros((0, info.channels), dtype=np.float32)
        self._frames_out = 0
        self._exhausted = False
        self._stop.clear()
        self._done.clear()
        self._decoder = threading.Thread(target=self._decode, args=(sound,), name="sound-decoder", daemon=True)
        self._decoder.start()
        try:
            self._stream = sd.OutputStream(samplerate=info.samplerate, channels=info.channels, dtype="float32",
                                           blocksize=self.block_frames, device=device, callback=self._callback,
                                           finished_callback=self._done.set)
            self._stream.start()
        except Exception as exc:  # noqa: BLE001 - PortAudioError and friends
            self._stop.set()
            self._done.set()
            raise SoundError(f"audio device {self.device_spec if self.device_spec is not None else 'default'}: "
                             f"cannot play {info.samplerate} Hz, {info.channels} channels ({exc})") from None
        return self.clock

    def _decode(self, sound: Soundtrack) -> None:
        try:
            for block in sound.blocks(self.block_frames):
                while not self._stop.is_set():
                    try:
                        self._queue.put(block, timeout=0.05)
                        break
                    except queue.Full:
                        continue
                if self._stop.is_set():
                    return
        except Exception as exc:  # noqa: BLE001
            self.error = f"decoding the soundtrack failed: {exc}"
        finally:
            self._exhausted = True

    def _callback(self, outdata, frames, time_info, status) -> None:
        import sounddevice as sd

        dac_delay = max(0.0, float(time_info.outputBufferDacTime) - float(time_info.currentTime))
        if not self.fill(outdata, self.host_clock() + dac_delay):
            raise sd.CallbackStop

    def fill(self, outdata: np.ndarray, heard_at: float) -> bool:
        """Copy the next frames into ``outdata`` (shape (frames, channels)) and anchor the clock.

        ``heard_at``: host time at which ``outdata[0]`` reaches the DAC. Returns
        False when the stream should stop (stopped, or the sound is over).
        """
        if self._stop.is_set():
            outdata.fill(0)
            return False
        self.clock.anchor(self._frames_out, heard_at)
        n = len(outdata)
        got = 0
        while got < n:
            if len(self._pending) == 0:
                try:
                    self._pending = self._queue.get_nowait()
                except queue.Empty:
                    break
            take = min(n - got, len(self._pending))
            outdata[got:got + take] = self._pending[:take]
            self._pending = self._pending[take:]
            got += take
        outdata[got:] = 0
        self._frames_out += got
        if got < n:
            if self._exhausted and self._queue.empty():
                return got > 0          # play the last partial block, stop at the next callback
            self.underruns += 1
        return True

    def stop(self) -> None:
        """Stop playing (any thread, never blocks: the callback ends the stream)."""
        self._stop.set()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def close(self) -> None:
        self._stop.set()
        stream, self._stream = self._stream, None
        if stream is not None:
            try:
                stream.close(ignore_errors=True)
            except Exception:  # noqa: BLE001
                pass
        self._done.set()

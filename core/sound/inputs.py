"""Live audio inputs: blocks of samples handed to listeners (voice commands, audio-driven joints).

* :class:`FileInput`: a sound file read block by block, in real time (a
  stand-in for a microphone on machines without one) or as fast as possible.
* :class:`MicInput`: a PortAudio input device (``sounddevice.InputStream``).
* :class:`core.sound.http_stream.HttpWavInput`: a WAV stream over HTTP (a phone head).

Every input calls ``listener(block, t_block_end)`` in its own thread, with a
float32 mono block (channels averaged) and the host time
(``time.monotonic``) at which the block's last sample was captured (file
input: when it was handed over). A listener must be quick (queue the work).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from core.sound.soundtrack import SoundError

Listener = Callable[[np.ndarray, float], None]


class _Input:
    samplerate: int = 16000
    block_frames: int = 320
    name = "input"

    def __init__(self) -> None:
        self._listeners: list[Listener] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: str | None = None
        self.blocks = 0

    def add_listener(self, listener: Listener) -> None:
        self._listeners.append(listener)

    def _emit(self, block: np.ndarray, t_end: float) -> None:
        mono = block.mean(axis=1) if block.ndim == 2 else block
        mono = np.ascontiguousarray(mono, dtype=np.float32)
        self.blocks += 1
        for cb in list(self._listeners):
            cb(mono, t_end)

    def stop(self) -> None:
        self._stop.set()

    def join(self, timeout: float = 5.0) -> None:
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()


class FileInput(_Input):
    """A sound file as a live input.

    Parameters
    ----------
    path : str or Path
        Any file ``soundfile`` reads.
    block_frames : int
        Frames per block (default: 20 ms).
    realtime : bool
        Hand blocks over at the file's pace (True) or as fast as the listeners take them.
    clock : callable
        Host time stamped on each block.
    """

    def __init__(self, path: str | Path, block_frames: int | None = None, realtime: bool = True,
                 clock: Callable[[], float] = time.monotonic):
        super().__init__()
        import soundfile

        self.path = Path(path)
        self.name = f"file:{self.path}"
        try:
            info = soundfile.info(str(self.path))
        except Exception as exc:  # noqa: BLE001
            raise SoundError(f"{self.path}: not a readable sound file ({exc})") from None
        self.samplerate = int(info.samplerate)
        self.block_frames = int(block_frames or self.samplerate // 50)
        self.realtime = realtime
        self.clock = clock

    def start(self) -> "FileInput":
        self._thread = threading.Thread(target=self._run, name="file-input", daemon=True)
        self._thread.start()
        return self

    def run(self) -> None:
        """Read the whole file in the calling thread (``realtime=False`` use: tests, benchmarks)."""
        self._run()

    def _run(self) -> None:
        import soundfile

        period = self.block_frames / self.samplerate
        t_next = self.clock()
        try:
            for block in soundfile.blocks(str(self.path), blocksize=self.block_frames, dtype="float32",
                                          always_2d=True):
                if self._stop.is_set():
                    return
                if self.realtime:
                    t_next += period
                    delay = t_next - self.clock()
                    if delay > 0 and self._stop.wait(delay):
                        return
                self._emit(block, self.clock())
        except Exception as exc:  # noqa: BLE001 - reported, the listeners see the input end
            self.error = f"{self.path}: {type(exc).__name__}: {exc}"


class MicInput(_Input):
    """A PortAudio input device (a microphone, a phone paired as a headset).

    Parameters
    ----------
    device : int, str or None
        Index, part of the name, or None for the default input.
    samplerate : int
    block_frames : int
    """

    def __init__(self, device: int | str | None = None, samplerate: int = 16000, block_frames: int = 320):
        super().__init__()
        self.device = device
        self.name = "mic" if device is None else f"mic:{device}"
        self.samplerate = int(samplerate)
        self.block_frames = int(block_frames)
        self._stream = None

    def start(self) -> "MicInput":
        try:
            import sounddevice as sd

            dev = self.device
            if isinstance(dev, str) and dev.isdigit():
                dev = int(dev)
            self._stream = sd.InputStream(samplerate=self.samplerate, blocksize=self.block_frames, channels=1,
                                          dtype="float32", device=dev, callback=self._callback)
            self._stream.start()
        except Exception as exc:  # noqa: BLE001 - PortAudioError, no device
            raise SoundError(f"microphone {self.device if self.device is not None else 'default'}: cannot open "
                             f"({exc}); use a file or stream input instead") from None
        return self

    def _callback(self, indata, frames, time_info, status) -> None:
        # inputBufferAdcTime: when the first frame was captured; the block ends frames/samplerate later.
        adc = float(time_info.inputBufferAdcTime) - float(time_info.currentTime)
        self._emit(indata.copy(), time.monotonic() + adc + frames / self.samplerate)

    def stop(self) -> None:
        super().stop()
        stream, self._stream = self._stream, None
        if stream is not None:
            stream.close(ignore_errors=True)

    @property
    def running(self) -> bool:
        return self._stream is not None and bool(self._stream.active)


def open_audio_input(spec: str):
    """``mic``, ``mic:DEVICE``, ``file:PATH`` or ``http(s)://...`` (a phone's WAV stream) -> an input, not started.

    Raises
    ------
    SoundError
        An unknown kind, or an input that cannot be opened (named).
    """
    from core.sound.http_stream import HttpWavInput   # it builds on this module

    kind, _, rest = spec.partition(":")
    if kind in ("http", "https"):
        return HttpWavInput(spec).open()
    if kind == "file" and rest:
        return FileInput(rest)
    if kind == "mic":
        return MicInput(rest or None)
    raise SoundError(f"audio input {spec!r}: expected mic, mic:DEVICE, file:PATH or http://PHONE:PORT/audio.wav")

"""Audio outputs: PortAudio (``sounddevice``) and a WAV file, both driving an :class:`AudioClock`.

An output plays one :class:`~core.sound.soundtrack.Soundtrack` at a time:
``start(sound)`` returns at once, ``stop()`` may be called from any thread
(the engine thread, when the motion is switched out or the e-stop latches) and
never blocks, ``clock`` tells how far the listener is. The sound is decoded
block by block by the output's own thread, never whole.

``WavFileOutput`` writes what a sound card would play into a WAV file, paced
like a device: by its own thread on the host clock in real time, or by
:meth:`WavFileOutput.pump` on a simulated clock (tests, the sync benchmark,
``render``). Its device model consumes ``samplerate`` frames per second of a
``device_clock`` (default: the host clock; a benchmark passes one that drifts)
and reports an anchor at every block, as PortAudio's callback does.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from core.sound.clock import AudioClock
from core.sound.soundtrack import SoundError, Soundtrack

#: Frames per block (about 23 ms at 44.1 kHz, 21 ms at 48 kHz).
BLOCK_FRAMES = 1024

#: The software string (RIFF INFO ``ISFT``) of every WAV this output writes: only a file carrying it is
#: replaced or removed, so a recording, a soundtrack or a library named by mistake is never overwritten.
WAV_MARK = "UPG Puppetry sound output"


def numbered_path(path: Path, k: int) -> Path:
    """The file of the ``k``-th sound (k >= 2) started on an output to ``path``: ``NAME.k.wav``."""
    return path.with_name(f"{path.stem}.{k}{path.suffix}")


def numbered_siblings(path: Path) -> list[Path]:
    """The existing ``NAME.K.wav`` (K >= 2) beside ``path``, by K: an earlier run's later items."""
    head, tail = f"{path.stem}.", path.suffix
    found = []
    try:
        entries = list(path.parent.iterdir())   # not glob: a name may hold glob's [ ] * ?
    except OSError:
        return []
    for p in entries:
        k = p.name[len(head):len(p.name) - len(tail)]
        if p.name.startswith(head) and p.name.endswith(tail) and k.isdigit() and int(k) >= 2 \
                and p.name == numbered_path(path, int(k)).name:
            found.append((int(k), p))
    return [p for _, p in sorted(found)]


def _is_riff_wave(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(12)
    except OSError:
        return False
    return head[:4] == b"RIFF" and head[8:12] == b"WAVE"


def written_by_us(path: Path) -> bool:
    """``path`` is a RIFF/WAVE file that a :class:`WavFileOutput` wrote (it carries :data:`WAV_MARK`)."""
    import soundfile

    if not _is_riff_wave(path):      # checked first: libsndfile would open other formats too
        return False
    try:
        with soundfile.SoundFile(str(path)) as f:
            return f.format == "WAV" and (f.software or "").startswith(WAV_MARK)
    except Exception:  # noqa: BLE001 - unreadable or not audio: not ours
        return False


def wav_target_problem(path: Path) -> str | None:
    """Why the WAV output may not write ``path`` (it exists and is not a WAV this output wrote), or None."""
    if not path.exists() and not path.is_symlink():
        return None
    if not path.is_file():
        return f"{path} exists and is not a file"
    if written_by_us(path):
        return None
    what = "a WAV file this program's sound output did not write" if _is_riff_wave(path) else "not a WAV file"
    return f"{path} exists and is {what}: refused, it would be overwritten (remove it or choose another name)"


class WavFileOutput:
    """Writes the sound being played into a WAV file, at a device's pace.

    Parameters
    ----------
    path : str or Path
        WAV file written (replaced) by the first :meth:`start`; the sounds started after it (the next
        items of a show) go to ``NAME.2.wav``, ``NAME.3.wav`` ...; 16-bit PCM, each sound's rate and channels.
        Only a missing file or one this output wrote (:data:`WAV_MARK`) is replaced (:class:`SoundError`
        otherwise), and the first start removes the ``NAME.K.wav`` an earlier run wrote, so the files
        beside ``path`` are this run's (``written`` lists them).
    block_frames : int
        Frames per device block.
    buffer_blocks : int
        Blocks queued ahead of the (modelled) DAC: the output latency.
    host_clock : callable
        Host time (default ``time.monotonic``, the engine's clock).
    device_clock : callable, optional
        The device's sample clock in seconds (default: the host clock).
    paced : bool
        True: a thread of its own pumps every block (real time). False: the
        caller calls :meth:`pump` (a simulated clock).
    """

    def __init__(self, path: str | Path, block_frames: int = BLOCK_FRAMES, buffer_blocks: int = 2,
                 host_clock: Callable[[], float] = time.monotonic,
                 device_clock: Callable[[], float] | None = None, paced: bool = True):
        self.path = Path(path)
        self.name = f"wav:{self.path}"
        self.block_frames = int(block_frames)
        self.buffer_blocks = int(buffer_blocks)
        self.host_clock = host_clock
        self.device_clock = device_clock or host_clock
        self.paced = paced
        self.clock: AudioClock | None = None
        self.error: str | None = None
        self.frames_written = 0
        self.starts = 0
        self.written: list[Path] = []
        self._file = None
        self._blocks: Iterator[np.ndarray] | None = None
        self._dev_t0: float | None = None
        self._samplerate = 1
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    # --- control ------------------------------------------------------------------
    def start(self, sound: Soundtrack) -> AudioClock:
        """Begin playing ``sound`` from its start (returns at once)."""
        import soundfile

        self.stop()
        self.join()
        info = sound.info
        target = self.path if self.starts == 0 else numbered_path(self.path, self.starts + 1)
        problem = wav_target_problem(target)   # checked again here: the file may have appeared since
        if problem:
            raise SoundError(problem)
        if self.starts == 0:
            self._remove_stale_siblings()
        self.starts += 1
        try:
            self._file = soundfile.SoundFile(str(target), "w", samplerate=info.samplerate,
                                             channels=info.channels, subtype="PCM_16", format="WAV")
        except Exception as exc:  # noqa: BLE001 - libsndfile and the OS report several types
            raise SoundError(f"{target}: cannot write the WAV output ({exc})") from None
        self._file.software = WAV_MARK    # before the first frame, so libsndfile puts it in the header
        self.written.append(target)
        self.clock = AudioClock(info.samplerate, self.block_frames)
        self._blocks = sound.blocks(self.block_frames)
        self._samplerate = info.samplerate
        self.frames_written = 0
        self._stop.clear()
        self._done.clear()
        self._dev_t0 = None       # set by the first block: the modelled DAC starts then, after its buffer
        if self.paced:
            self._thread = threading.Thread(target=self._run, name="wav-output", daemon=True)
            self._thread.start()
        return self.clock

    def _remove_stale_siblings(self) -> None:
        # An earlier run's NAME.K.wav beyond this run's items would pass for this run's sound: removed
        # (only those this output wrote; any other file is left, and refused if this run reaches it).
        for p in numbered_siblings(self.path):
            if written_by_us(p):
                try:
                    p.unlink()
                except OSError as exc:
                    raise SoundError(f"{p}: cannot remove an earlier run's WAV output ({exc.strerror})") from None

    def stop(self) -> None:
        """Stop playing (any thread, never blocks); the file is closed by the output's thread."""
        self._stop.set()
        if not self.paced:
            self._finish()

    def join(self, timeout: float = 2.0) -> None:
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self._thread = None

    def close(self) -> None:
        self.stop()
        self.join()
        self._finish()

    @property
    def done(self) -> bool:
        """The sound ended, was stopped, or failed."""
        return self._done.is_set()

    # --- the device model ------------------------------------------------------------
    def consumed_frames(self, device_time: float | None = None) -> int:
        """Frames the modelled DAC has played at ``device_time`` (device clock; default now)."""
        if self._dev_t0 is None:
            return 0
        t = self.device_clock() if device_time is None else device_time
        return max(0, int((t - self._dev_t0) * self._samplerate))

    @property
    def latency_s(self) -> float:
        """Time from a block's write to its first frame being heard (the queued blocks)."""
        return self.buffer_blocks * self.block_frames / self._samplerate

    def pump(self, now: float | None = None) -> None:
        """Write the blocks the device needs by now and report an anchor (the audio callback's work)."""
        with self._lock:
            if self.clock is None or self._done.is_set():   # not started, or over
                return
            if self._stop.is_set():
                self._finish()
                return
            now = self.host_clock() if now is None else now
            device_now = self.device_clock()
            if self._dev_t0 is None:   # the first callback: frame 0 is heard once the buffer ahead of it has played
                self._dev_t0 = device_now + self.latency_s
            consumed = self.consumed_frames(device_now)
            ahead = self.buffer_blocks * self.block_frames
            try:
                while self.frames_written < consumed + ahead:
                    block = next(self._blocks, None)
                    if block is None:
                        if consumed >= self.frames_written:   # the last frame was heard
                            self._finish()
                        break
                    self._file.write(block)
                    self.frames_written += len(block)
            except Exception as exc:  # noqa: BLE001 - a full disk, a decoding error: stop, say why
                self.error = f"{self.path}: {type(exc).__name__}: {exc}"
                self._finish()
                return
            # The device pointer, read in the callback: when frame `consumed` is (or, before the DAC has
            # started, will be) heard, on the host clock.
            consumed = min(consumed, self.frames_written)
            heard_at = now + (self._dev_t0 + consumed / self._samplerate - device_now)
            self.clock.anchor(consumed, heard_at)

    def _run(self) -> None:
        period = self.block_frames / self._samplerate
        while not self._done.is_set():
            self.pump()
            if self._stop.wait(period / 2):
                self._finish()

    def _finish(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            try:
                f.close()
            except Exception as exc:  # noqa: BLE001
                self.error = self.error or f"{self.path}: {exc}"
        self._done.set()


def list_devices() -> list[dict]:
    """PortAudio output devices: ``[{"index", "name", "hostapi", "channels", "default_samplerate", "default"}]``.

    Empty when PortAudio finds none (no sound card) or is not installed.
    """
    try:
        import sounddevice as sd

        devices = sd.query_devices()
        default_out = sd.default.device[1] if sd.default.device is not None else -1
        apis = sd.query_hostapis()
    except Exception:  # noqa: BLE001 - no PortAudio library, no sound system
        return []
    out = []
    for i, d in enumerate(devices):
        if d["max_output_channels"] > 0:
            out.append({"index": i, "name": d["name"], "hostapi": apis[d["hostapi"]]["name"],
                        "channels": d["max_output_channels"], "default_samplerate": d["default_samplerate"],
                        "default": i == default_out})
    return out


def build_output(spec: str):
    """An output from ``wav:PATH``, ``portaudio``, ``portaudio:N`` or ``portaudio:NAME``; None for ``none``.

    Raises
    ------
    SoundError
        Unknown kind (the message lists the kinds), a WAV output without a path, one not named
        ``*.wav``, one whose folder does not exist or is not writable, or one that would replace a
        file (``FILE`` or a ``FILE.K.wav`` beside it) that is not a WAV this output wrote (checked
        before a show starts, not found out when the first sound begins).
    """
    from core.io.atomic import output_folder_problem

    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    if kind == "none":
        return None
    if kind == "wav":
        if not rest:
            raise SoundError(f"--audio {spec!r}: 'wav' needs a file, e.g. wav:out.wav")
        path = Path(rest).expanduser()
        problem = _wav_suffix_problem(path) or output_folder_problem(path) or _wav_files_problem(path)
        if problem:
            raise SoundError(f"--audio {spec!r}: {problem}")
        return WavFileOutput(path)
    if kind == "portaudio":
        from core.sound.portaudio import PortAudioOutput

        return PortAudioOutput(rest or None)
    raise SoundError(f"--audio {spec!r}: expected wav:FILE, portaudio[:DEVICE] or none")


def _wav_suffix_problem(path: Path) -> str | None:
    # a slip such as wav:show.upglib would replace the library with sound
    if path.suffix.lower() != ".wav":
        return f"{path}: a WAV output's file must end in .wav"
    return None


def _wav_files_problem(path: Path) -> str | None:
    """Why ``path`` or a ``NAME.K.wav`` beside it may not be replaced (not a WAV this output wrote), or None."""
    for p in [path, *numbered_siblings(path)]:
        problem = wav_target_problem(p)
        if problem:
            return problem
    return None

"""A soundtrack: an encoded sound file (WAV, FLAC, OGG, MP3) kept as it was given, with its checksum.

The bytes are kept encoded (an OGG or MP3 is a tenth of its decoded size) and
decoded block by block while it plays (:meth:`Soundtrack.blocks`), never whole.
Reading goes through ``soundfile`` (libsndfile), the well-kept library for these
formats; a file libsndfile cannot decode completely is refused when it is
added, with an error naming the file, so a library never holds a sound that
fails halfway through a show.
"""

from __future__ import annotations

import hashlib
import io
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import UPGError

#: Containers accepted (libsndfile's names). Others libsndfile reads (AIFF, CAF ...) are refused on purpose:
#: a show file should hold formats every tool opens.
FORMATS = {"WAV": "wav", "WAVEX": "wav", "FLAC": "flac", "OGG": "ogg", "MP3": "mp3"}
#: Largest sound file accepted (a library member holds at most 1 GiB).
MAX_SOUND_BYTES = 512 * 2**20
#: Frames decoded per block while checking or streaming.
BLOCK_FRAMES = 4096


class SoundError(UPGError):
    """A sound file is missing, corrupt or of an unsupported kind; the message names it."""


@dataclass(frozen=True)
class SoundInfo:
    """What a soundtrack holds (read from its header and checked by decoding it through)."""

    format: str        # libsndfile container name: WAV, FLAC, OGG, MP3
    subtype: str       # e.g. PCM_16, VORBIS, MPEG_LAYER_III
    samplerate: int
    channels: int
    frames: int

    @property
    def duration(self) -> float:
        """Seconds."""
        return self.frames / self.samplerate if self.samplerate else 0.0


class Soundtrack:
    """An encoded sound and its description.

    Parameters
    ----------
    data : bytes
        The file's bytes as given (never re-encoded).
    info : SoundInfo
    filename : str
        Name it was added from (for people; not a path that must exist).
    sha256 : str, optional
        Checked against ``data`` when given (a library load passes the stored one).
    """

    def __init__(self, data: bytes, info: SoundInfo, filename: str = "", sha256: str | None = None):
        digest = hashlib.sha256(data).hexdigest()
        if sha256 is not None and sha256 != digest:
            raise SoundError(f"{filename or 'sound'}: checksum mismatch (the data is corrupt)")
        self.data = bytes(data)
        self.info = info
        self.filename = filename
        self.sha256 = digest

    @property
    def extension(self) -> str:
        return FORMATS[self.info.format]

    @classmethod
    def from_file(cls, path: str | Path) -> "Soundtrack":
        """Read and check a sound file.

        Raises
        ------
        SoundError
            Missing, too large, not a sound, an unsupported container, or damaged
            (fails to decode to its end); the message names the file.
        """
        path = Path(path)
        try:
            size = path.stat().st_size
            if size > MAX_SOUND_BYTES:
                raise SoundError(f"{path}: {size} bytes; a soundtrack is at most {MAX_SOUND_BYTES} bytes")
            data = path.read_bytes()
        except FileNotFoundError:
            raise SoundError(f"{path}: no such file") from None
        except OSError as exc:
            raise SoundError(f"{path}: cannot read ({exc.strerror or exc})") from None
        return cls.from_bytes(data, str(path))

    @classmethod
    def from_bytes(cls, data: bytes, label: str, sha256: str | None = None, full: bool = True,
                   filename: str | None = None) -> "Soundtrack":
        """Check encoded bytes (``full``: decoding them through, block by block) and wrap them."""
        info = probe(data, label, full)
        return cls(data, info, Path(label).name if filename is None else filename, sha256)

    def open(self):
        """A ``soundfile.SoundFile`` reading the encoded bytes (seekable, streamed)."""
        import soundfile

        return soundfile.SoundFile(io.BytesIO(self.data))

    def blocks(self, frames: int = BLOCK_FRAMES, start_frame: int = 0) -> Iterator[np.ndarray]:
        """Decode block by block: float32 arrays of shape (<= frames, channels)."""
        with self.open() as f:
            if start_frame:
                f.seek(min(start_frame, self.info.frames))
            while True:
                block = f.read(frames, dtype="float32", always_2d=True)
                if len(block) == 0:
                    return
                yield block

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Soundtrack) and other.sha256 == self.sha256 and other.info == self.info

    def __repr__(self) -> str:
        i = self.info
        return (f"Soundtrack({self.filename!r}, {i.format}/{i.subtype}, {i.samplerate} Hz, {i.channels} ch, "
                f"{i.duration:.2f} s)")


def probe(data: bytes, label: str, full: bool = True) -> SoundInfo:
    """Header and (``full``) a decode to the end of ``data``; :class:`SoundError` naming ``label`` if wrong.

    A library load passes ``full=False``: the sound was decoded through when it
    was added and its SHA-256 is checked, so the header is enough.
    """
    import soundfile

    if len(data) == 0:
        raise SoundError(f"{label}: empty file, not a sound")
    _check_riff_length(data, label)
    try:
        with soundfile.SoundFile(io.BytesIO(data)) as f:
            info = SoundInfo(f.format, f.subtype, int(f.samplerate), int(f.channels), int(f.frames))
            if info.format not in FORMATS:
                raise SoundError(f"{label}: {info.format} sound files are not supported "
                                 f"(use {', '.join(sorted(set(FORMATS) - {'WAVEX'}))})")
            if info.samplerate <= 0 or info.channels <= 0:
                raise SoundError(f"{label}: header says {info.samplerate} Hz, {info.channels} channels")
            if not full:
                return info
            decoded = 0
            while True:
                block = f.read(BLOCK_FRAMES * 4, dtype="float32", always_2d=True)
                if len(block) == 0:
                    break
                if not np.isfinite(block).all():
                    raise SoundError(f"{label}: damaged sound (non-finite samples near frame {decoded})")
                decoded += len(block)
    except SoundError:
        raise
    except Exception as exc:  # noqa: BLE001 - libsndfile reports damage as several exception types
        text = re.sub(r"^Error opening <_io\.BytesIO object at 0x[0-9a-f]+>: ", "", str(exc)).strip()
        raise SoundError(f"{label}: not a readable sound file ({text or type(exc).__name__})") from None
    if decoded == 0:
        raise SoundError(f"{label}: the sound holds no samples")
    if info.frames > 0 and abs(decoded - info.frames) > BLOCK_FRAMES * 4:
        raise SoundError(f"{label}: damaged sound (header says {info.frames} frames, {decoded} decode)")
    # MP3/OGG headers may only estimate the length: keep what actually decodes.
    return SoundInfo(info.format, info.subtype, info.samplerate, info.channels, decoded)


def _check_riff_length(data: bytes, label: str) -> None:
    """A WAV cut short: libsndfile would silently play what is left, so it is refused here."""
    if len(data) >= 12 and data[:4] == b"RIFF" and data[8:12] == b"WAVE":
        declared = struct.unpack("<I", data[4:8])[0] + 8
        # 0 and 0xFFFFFFFF mark a stream written without knowing its length: nothing to compare.
        if declared not in (8, 0xFFFFFFFF + 8) and declared > len(data):
            raise SoundError(f"{label}: damaged sound (truncated: the header declares {declared} bytes, "
                             f"the file has {len(data)})")

"""A soundtrack muxed into a rendered MP4, with the ffmpeg that ``imageio-ffmpeg`` ships.

Why ffmpeg and not OpenCV: OpenCV's ``VideoWriter`` writes video streams only.
``imageio-ffmpeg`` is a registry package that carries its own static ffmpeg
binary (no system install, no download at run time), so the render command
can mux the motion's soundtrack on any machine the tests run on.

The video stream is copied as it is (no re-encode); the sound is encoded to
AAC (every player reads it in MP4) and cut to the video's length. The result
is written to a temporary file beside the output and moved into place, so a
failed mux leaves an existing output untouched.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path

from core.errors import UPGError
from core.io.atomic import _target_mode

#: How long ffmpeg may take (a render of minutes muxes in seconds).
MUX_TIMEOUT_S = 300.0
#: AAC bit rate of the muxed sound.
AUDIO_BITRATE = "160k"


class MuxError(UPGError):
    """ffmpeg is missing or could not mux the sound (the message names the file)."""


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary ``imageio-ffmpeg`` ships.

    Raises
    ------
    MuxError
        The package is not installed, or its binary is missing.
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise MuxError("muxing a soundtrack into an MP4 needs the 'imageio-ffmpeg' package "
                       "(pip install imageio-ffmpeg), or render with --no-sound") from None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:
        raise MuxError(f"imageio-ffmpeg has no ffmpeg binary for this machine ({exc}); render with --no-sound") from None


def mux_sound(video: str | Path, sound_bytes: bytes, sound_extension: str, out: str | Path,
              seconds: float) -> None:
    """Write ``out``: ``video``'s stream plus the sound, cut to ``seconds``.

    Parameters
    ----------
    video : path
        An MP4 with one video stream (not changed).
    sound_bytes : bytes
        An encoded sound file (WAV, FLAC, OGG, MP3: what a ``Soundtrack`` holds).
    sound_extension : str
        Its extension with the dot (``".wav"``), so ffmpeg picks the demuxer.
    out : path
        The MP4 to write (atomically; may be the same folder as ``video``).
    seconds : float
        Length of the result (the video's length).

    Raises
    ------
    MuxError
        ffmpeg missing or failing; ``out`` is then unchanged.
    """
    exe = ffmpeg_exe()
    out = Path(out)
    folder = out.parent if str(out.parent) else Path(".")
    fd_a, audio = tempfile.mkstemp(prefix=f".{out.stem}.sound.", suffix=sound_extension, dir=folder)
    fd_o, tmp = tempfile.mkstemp(prefix=f".{out.stem}.mux.", suffix=".mp4", dir=folder)
    os.close(fd_o)
    try:
        with os.fdopen(fd_a, "wb") as fh:
            fh.write(sound_bytes)
        cmd = [exe, "-nostdin", "-y", "-loglevel", "error", "-i", str(video), "-i", audio,
               "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", AUDIO_BITRATE,
               "-t", f"{float(seconds):.6f}", "-movflags", "+faststart", tmp]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=MUX_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise MuxError(f"{out}: ffmpeg did not finish muxing the sound within {MUX_TIMEOUT_S:.0f} s") from None
        if proc.returncode != 0 or os.path.getsize(tmp) == 0:
            tail = " ".join((proc.stderr or "").strip().splitlines()[-3:])
            raise MuxError(f"{out}: ffmpeg could not mux the sound (exit {proc.returncode}: {tail or 'no output'})")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, _target_mode(out))       # as every atomic write here: the old file's, or the umask's
        os.replace(tmp, out)
    finally:
        for path in (audio, tmp):
            try:
                os.unlink(path)
            except FileNotFoundError:
                pass


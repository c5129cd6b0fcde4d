"""Speech through espeak-ng (the Debian package's command line): synthesis into WAV files.

Used by "say" events (speech out, aligned like a soundtrack) and by the voice
command tests and benchmark, which need real synthesised speech. The command
is run with a timeout; a missing espeak-ng is a clear :class:`SpeechError`.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from core.errors import UPGError

#: Longest text spoken by one event (characters).
MAX_TEXT = 2000


class SpeechError(UPGError):
    """espeak-ng is missing or failed; the message says which text and voice."""


def espeak_command() -> str:
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise SpeechError("espeak-ng is not installed (Debian: apt-get install espeak-ng)")
    return exe


def synthesise(text: str, path: str | Path, voice: str = "en-us", speed_wpm: int = 160, pitch: int = 50,
               amplitude: int = 100, timeout_s: float = 30.0) -> Path:
    """Speak ``text`` into the WAV file ``path`` (22050 Hz mono, 16 bit); returns ``path``.

    Parameters
    ----------
    voice : str
        An espeak-ng voice, optionally with a variant: ``en-us``, ``en-gb+m3``, ``en-us+f3``.
    speed_wpm : int
        Words per minute (espeak-ng's ``-s``, 80-450).
    pitch : int
        0-99.
    """
    if not isinstance(text, str) or not text.strip():
        raise SpeechError("nothing to say (empty text)")
    if len(text) > MAX_TEXT:
        raise SpeechError(f"text of {len(text)} characters; at most {MAX_TEXT} per event")
    if not (80 <= speed_wpm <= 450 and 0 <= pitch <= 99):
        raise SpeechError(f"speed {speed_wpm} wpm must be 80-450 and pitch {pitch} 0-99")
    path = Path(path)
    cmd = [espeak_command(), "-v", voice, "-s", str(int(speed_wpm)), "-p", str(int(pitch)),
           "-a", str(int(amplitude)), "-w", str(path), "--", text]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise SpeechError(f"espeak-ng took more than {timeout_s:g} s for {text[:40]!r}") from None
    if proc.returncode != 0 or not path.exists() or path.stat().st_size <= 44:
        why = (proc.stderr or proc.stdout).strip() or f"exit code {proc.returncode}"
        raise SpeechError(f"espeak-ng could not say {text[:40]!r} with voice {voice!r}: {why}")
    return path

"""Shared builders for the sound tests (no tests here): synthetic sounds, a simulated clock."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_tone(path: Path, seconds: float = 1.0, samplerate: int = 8000, channels: int = 1,
               freq: float = 440.0, fmt: str | None = None) -> Path:
    """A sine tone with a click every 0.25 s (so a shifted copy does not match), written by soundfile."""
    import soundfile as sf

    t = np.arange(int(seconds * samplerate)) / samplerate
    x = 0.2 * np.sin(2 * np.pi * freq * t)
    x[(np.arange(len(t)) % (samplerate // 4)) < 20] = 0.9
    data = np.stack([x] * channels, axis=1) if channels > 1 else x
    sf.write(str(path), data, samplerate, format=fmt)
    return path


class SimClock:
    """A host clock moved by hand."""

    def __init__(self, t: float = 100.0):
        self.t = t

    def __call__(self) -> float:
        return self.t

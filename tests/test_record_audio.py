"""The microphone beside a take: ``AudioTake`` aligns by host time; ``core record --audio-input`` stores it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("soundfile")

from core.sound.soundtrack import SoundError  # noqa: E402
from core.sound.take_audio import AudioTake  # noqa: E402
from tests.sound_support import write_tone  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SR = 16000


def _decode(sound) -> np.ndarray:
    return np.concatenate([b[:, 0] for b in sound.blocks()])


def _feed(take: AudioTake, start: float, seconds: float, click_at: float) -> None:
    """Blocks of 20 ms whose first sample was captured at host time ``start``; one click at ``click_at``."""
    n = int(seconds * SR)
    x = np.zeros(n, dtype=np.float32)
    k = int(round((click_at - start) * SR))
    x[k:k + 8] = 0.9
    for i in range(0, n, 320):
        block = x[i:i + 320]
        take.listener(block, start + (i + len(block)) / SR)


@pytest.mark.parametrize("sound_start", [-0.7, 0.0, 0.4])
def test_the_sound_is_aligned_to_the_takes_first_frame_by_host_time(tmp_path, sound_start):
    t0 = 1000.0                                   # the take's first frame (host clock)
    take = AudioTake(SR, workdir=tmp_path)
    _feed(take, t0 + sound_start, 3.0, click_at=t0 + 1.25)
    sound = take.finish(t0, 2.0)
    x = _decode(sound)
    assert x.size == 2 * SR and sound.info.samplerate == SR
    click = int(np.flatnonzero(x > 0.5)[0])
    assert abs(click / SR - 1.25) <= 1.0 / SR     # where it was heard on the take's clock, to the sample
    assert take.offset_s == pytest.approx(-sound_start, abs=1.0 / SR)
    if sound_start > 0:
        assert not np.any(x[: int(sound_start * SR) - 1])   # silence before the sound began
    take.close()


def test_a_take_with_no_sound_says_so(tmp_path):
    take = AudioTake(SR, workdir=tmp_path)
    with pytest.raises(SoundError, match="no sound"):
        take.finish(0.0, 1.0)
    take.close()


def _record(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", "record", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def test_record_stores_the_sound_as_the_takes_soundtrack_and_beside_a_file(tmp_path):
    from core.io.library import Library

    tone = write_tone(tmp_path / "mic.wav", seconds=4.0, samplerate=SR, freq=440.0)
    lib = tmp_path / "takes.upglib"
    proc = _record("--source", "demo://?seconds=5", "--seconds", "1.5", "--audio-input", f"file:{tone}",
                   "-o", f"{lib}::wave", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    library = Library.load(lib)
    clip = library.get("wave").recording
    sound = library.sounds["wave"]
    # as long as the take (plus one frame), within one audio block of the file input
    assert abs(sound.info.duration - (clip.duration + 1.0 / clip.frame_rate)) < 0.03
    x = _decode(sound)
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / sound.info.samplerate)
    assert spec[np.abs(f - 440.0) < 20].sum() > 0.5 * spec.sum()          # the input's tone

    out = tmp_path / "take.csv"
    proc = _record("--source", "demo://?seconds=5", "--seconds", "1.0", "--audio-input", f"file:{tone}",
                   "-o", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and out.with_suffix(".wav").is_file()


def test_a_bad_audio_input_fails_before_recording(tmp_path):
    out = tmp_path / "take.csv"
    for spec, named in (("file:" + str(tmp_path / "missing.wav"), "missing.wav"), ("speaker", "speaker")):
        proc = _record("--source", "demo://", "--seconds", "1", "--audio-input", spec, "-o", str(out), cwd=tmp_path)
        assert proc.returncode == 2, (proc.returncode, proc.stderr)
        assert named in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()

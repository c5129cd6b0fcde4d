"""``python -m core render ... -o OUT.mp4`` with a soundtrack: the sound is in the file, in time, cut to the video."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="muxing needs imageio-ffmpeg (pip install imageio-ffmpeg)")
cv2 = pytest.importorskip("cv2")

from tests.sound_support import write_tone  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
RATE = 16000


def _render(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "core", "render", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def _decoded_sound(mp4: Path) -> np.ndarray:
    """The MP4's audio stream decoded by the same ffmpeg, mono 16 kHz float; empty if it has none."""
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-hide_banner", "-i", str(mp4)],
                           capture_output=True, text=True, timeout=60)
    if "Audio:" not in probe.stderr:
        assert "Video:" in probe.stderr, probe.stderr
        return np.zeros(0)
    proc = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-loglevel", "error", "-i", str(mp4),
                           "-map", "0:a:0?", "-f", "s16le", "-ac", "1", "-ar", str(RATE), "-"],
                          capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr.decode(errors="replace")
    return np.frombuffer(proc.stdout, dtype="<i2").astype(np.float64) / 32768.0


def _video_frames(mp4: Path) -> int:
    cap = cv2.VideoCapture(str(mp4))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def _tone_power(x: np.ndarray, freq: float) -> float:
    """Share of the signal's power within 20 Hz of ``freq``."""
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / RATE)
    return float(spec[np.abs(f - freq) < 20].sum() / max(spec.sum(), 1e-300))


def test_a_sound_file_is_muxed_from_the_start_and_cut_to_the_video(tmp_path):
    tone = write_tone(tmp_path / "tone.wav", seconds=3.0, samplerate=RATE, freq=660.0)
    out = tmp_path / "wave.mp4"
    proc = _render("demo", "-o", str(out), "--seconds", "1.0", "--fps", "20", "--width", "96", "--height", "72",
                   "--no-physics", "--sound", str(tone), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "with sound" in proc.stdout
    assert _video_frames(out) == 21                       # 0 .. 1 s at 20 fps
    sound = _decoded_sound(out)
    # cut to the video's length (21 frames / 20 fps = 1.05 s), give or take one AAC frame
    assert abs(sound.size / RATE - 1.05) < 0.06, sound.size / RATE
    assert _tone_power(sound[RATE // 10: RATE], 660.0) > 0.5            # the file's tone, not noise
    # the clicks every 0.25 s of the tone file land where they are in the file (within 25 ms)
    clicks = np.flatnonzero(np.abs(sound) > 0.6)
    assert clicks.size and abs(clicks[clicks > RATE // 8][0] / RATE - 0.25) < 0.025
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temporary files left


def test_a_library_motion_brings_its_soundtrack_and_no_sound_leaves_it_out(tmp_path):
    from core.io.library import Library
    from core.io.library.motion import Motion
    from core.sound.soundtrack import Soundtrack
    from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart

    wave = LearnedMotion((JointModel("r_shoulder_pitch", DiscretePart(0.0, [0.0], [60.0]),
                                     RhythmicPart([1.0], [0.0], [0.0], [[15.0]])),),
                         omega=2 * np.pi, duration=1.0, meta={"name": "wave"})
    lib_path = tmp_path / "show.upglib"
    library = Library(path=lib_path)
    library.add(Motion.from_model("wave", wave))
    library.set_sound("wave", Soundtrack.from_file(write_tone(tmp_path / "w.wav", seconds=2.0, samplerate=RATE,
                                                              freq=440.0)))
    library.save(lib_path)
    spec = f"{lib_path}::wave"
    out, silent = tmp_path / "wave.mp4", tmp_path / "silent.mp4"
    proc = _render(spec, "-o", str(out), "--fps", "10", "--width", "64", "--height", "48", "--no-physics",
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert _tone_power(_decoded_sound(out)[RATE // 10:], 440.0) > 0.5
    proc = _render(spec, "-o", str(silent), "--fps", "10", "--width", "64", "--height", "48", "--no-physics",
                   "--no-sound", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert _decoded_sound(silent).size == 0 and _video_frames(silent) == 11


def test_a_bad_sound_file_fails_before_rendering_and_leaves_the_output_alone(tmp_path):
    out = tmp_path / "keep.mp4"
    out.write_bytes(b"the old file")
    junk = tmp_path / "junk.wav"
    junk.write_bytes(b"RIFF not really a wave file")
    for sound in (junk, tmp_path / "missing.wav"):
        proc = _render("demo", "-o", str(out), "--seconds", "0.5", "--no-physics", "--sound", str(sound),
                       cwd=tmp_path)
        assert proc.returncode == 2, (proc.returncode, proc.stderr)
        assert sound.name in proc.stderr and "Traceback" not in proc.stderr
    assert out.read_bytes() == b"the old file"


def test_an_output_in_a_missing_folder_is_named_as_given(tmp_path):
    # With a sound the frames go to a hidden silent video first: the error named that file.
    wav = write_tone(tmp_path / "t.wav", seconds=0.5)
    for extra in ([], ["--sound", str(wav)]):
        out = tmp_path / "no" / "clip.mp4"
        proc = _render("demo", "-o", str(out), "--seconds", "0.5", "--no-physics", *extra, cwd=tmp_path)
        assert proc.returncode == 2 and f"{out}: folder" in proc.stderr and ".video" not in proc.stderr, proc.stderr

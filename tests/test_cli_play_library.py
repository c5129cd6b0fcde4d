"""``python -m core play LIB::NAME``: what ``train -o LIB::NAME`` writes plays without exporting a JSON first."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import soundfile

from core.io.library import Library
from core.io.library.transfer import save_motion_to_library
from core.optim import fit
from core.sound.soundtrack import Soundtrack
from core.trajectory import JointTrajectory

REPO = Path(__file__).resolve().parents[1]


def wave_demo(seconds: float = 4.0, fps: float = 30.0) -> JointTrajectory:
    t = np.arange(int(seconds * fps)) / fps
    angles = np.column_stack([40 + 15 * np.cos(2 * np.pi * 1.2 * t), 30 + 10 * np.sin(2 * np.pi * 1.2 * t)])
    return JointTrajectory(t, angles, ("r_shoulder_pitch", "r_elbow"), source="synthetic wave")


def _play(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", "play", *args, "--sink", "mujoco", "--status-every", "0"],
                          cwd=REPO, capture_output=True, text=True, timeout=240,
                          env={**os.environ, "MUJOCO_GL": "egl"})


def test_play_takes_a_library_motion_and_says_its_sound_is_not_played(tmp_path):
    lib_path = tmp_path / "show.upglib"
    save_motion_to_library(f"{lib_path}::wave", fit(wave_demo(seconds=4.0), "fast"))
    r = _play(f"{lib_path}::wave", "--seconds", "0.5")
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"playing {lib_path}::wave on mujoco" in r.stdout
    assert "soundtrack" not in r.stdout
    wav = tmp_path / "beep.wav"
    soundfile.write(wav, 0.1 * np.sin(np.linspace(0, 2000, 8000)), 8000)
    lib = Library.load(lib_path)
    lib.set_sound("wave", Soundtrack.from_file(wav))
    lib.save()
    r = _play(f"{lib_path}::wave", "--seconds", "0.2")
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"note: {lib_path}::wave has a soundtrack; play does not play sound" in r.stdout


def test_play_names_the_library_and_its_motions_when_the_name_is_wrong(tmp_path):
    lib_path = tmp_path / "show.upglib"
    save_motion_to_library(f"{lib_path}::wave", fit(wave_demo(seconds=4.0), "fast"))
    before = lib_path.read_bytes()
    r = _play(f"{lib_path}::nope", "--seconds", "0.5")
    assert r.returncode == 2 and f"{lib_path}: no motion 'nope' (it has: wave)" in r.stderr, r.stderr
    r = _play(f"{tmp_path / 'absent.upglib'}::wave", "--seconds", "0.5")
    assert r.returncode == 2 and "absent.upglib" in r.stderr and "no such file" in r.stderr, r.stderr
    assert lib_path.read_bytes() == before

"""``render`` refuses a length, frame rate or contact sheet that would run for hours or fill memory."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("flags, said", [
    (["--seconds", "1e6"], "--seconds must be at most 3600"),
    (["--fps", "1000"], "--fps must be at most 240"),
    (["--sheet", "-2"], "--sheet must be >= 0"),
    (["--sheet", "100000"], "--sheet 100000 of 320x240 frames holds 7324 Mpx in memory; at most 64 Mpx"),
])
def test_a_render_too_long_or_too_large_is_refused_before_it_starts(tmp_path, flags, said):
    out = tmp_path / "x.png"
    proc = subprocess.run([sys.executable, "-m", "core", "render", "demo", "-o", str(out), *flags],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and said in proc.stderr, proc.stderr
    assert not out.exists()

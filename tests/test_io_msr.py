"""MSR Action3D reader on the real recordings, and its errors on malformed files."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InputFormatError
from core.io.msr import MSR_FPS, read_msr, write_msr
from core.joint_sets import KINECT_V1

#: Files of subjects 1-5 that hold all-zero (lost) frames, with their lost-frame counts.
LOST = {
    "a07_s04_e01": 36, "a13_s02_e02": 12, "a13_s02_e03": 12, "a14_s03_e01": 9,
    "a20_s02_e01": 32, "a20_s02_e02": 29, "a20_s02_e03": 33,
}


@pytest.mark.needs_data
def test_all_real_clips_load_and_lost_frames_are_marked(msr_files):
    assert len(msr_files) == 270
    with_lost = {}
    for path in msr_files:
        clip = read_msr(path)
        assert clip.joint_set is KINECT_V1
        assert 13 <= clip.n_frames <= 100, path.name
        assert clip.frame_rate == pytest.approx(MSR_FPS)
        # Valid joints are real positions: finite, within a few metres of the sensor, never the 0,0,0 marker.
        ok = clip.valid
        assert np.isfinite(clip.positions[ok]).all()
        assert np.all(np.abs(clip.positions[ok]) < 5.0)
        assert not np.any(np.all(clip.positions[ok] == 0.0, axis=-1))
        assert np.all(np.isnan(clip.positions[~ok]))
        if clip.lost_frames.any():
            with_lost[path.name[:11]] = int(clip.lost_frames.sum())
        assert clip.meta["action"] == int(path.name[1:3])
    assert with_lost == LOST


@pytest.mark.needs_data
def test_real_clip_round_trips_through_write_msr(msr_dir, tmp_path):
    src = read_msr(msr_dir / "a20_s02_e01_skeleton3D.txt")
    out = tmp_path / "copy_skeleton3D.txt"
    write_msr(src, out)
    back = read_msr(out)
    np.testing.assert_array_equal(back.valid, src.valid)
    np.testing.assert_allclose(back.positions, src.positions, atol=1e-6, equal_nan=True)


def _frames(n: int) -> list[str]:
    rng = np.random.default_rng(0)
    return [f"{x:.5f} {y:.5f} {z:.5f} 0" for x, y, z in rng.normal(0, 1, (20 * n, 3))]


@pytest.mark.parametrize("case,line,message", [
    ("truncated", 30, "truncated"),
    ("columns", 7, "expected 4 columns"),
    ("nan", 12, "non-finite"),
    ("text", 25, "non-numeric"),
    ("blank", 5, "blank line inside a frame"),
])
def test_malformed_msr_names_file_and_line(tmp_path, case, line, message):
    lines = _frames(2)
    if case == "truncated":
        lines = lines[:30]
    elif case == "columns":
        lines[6] = "0.1 0.2 0.3"
    elif case == "nan":
        lines[11] = "nan 0.2 0.3 0"
    elif case == "text":
        lines[24] = "0.1 zero 0.3 0"
    else:
        lines.insert(4, "")
    path = tmp_path / f"{case}_skeleton3D.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputFormatError, match=message) as info:
        read_msr(path)
    assert info.value.path == str(path) and info.value.line == line
    assert f"line {line}" in str(info.value)


def test_empty_and_missing_files(tmp_path):
    empty = tmp_path / "e.txt"
    empty.write_text("\n\n")
    with pytest.raises(InputFormatError, match="no frames"):
        read_msr(empty)
    with pytest.raises(InputFormatError, match="file not found"):
        read_msr(tmp_path / "missing.txt")

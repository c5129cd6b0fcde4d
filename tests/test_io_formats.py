"""load_skeleton: format detection by extension and content, demo:// addresses, clear errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from core.demo import DemoPerformer
from core.errors import InputFormatError
from core.io.formats import detect_format, load_skeleton, save_skeleton
from core.io.msr import write_msr
from core.joint_sets import KINECT_V1
from tests.test_io_bvh import cmu_bvh_text


@pytest.fixture()
def files(tmp_path):
    clip = DemoPerformer(seed=2, seconds=2.0).clip()
    msr = tmp_path / "take_skeleton3D.txt"
    write_msr(clip, msr)
    csv = tmp_path / "take.csv"
    save_skeleton(clip, csv)
    bvh = tmp_path / "take.bvh"
    bvh.write_text(cmu_bvh_text(3))
    return {"msr": msr, "csv": csv, "bvh": bvh, "clip": clip}


def test_extension_and_content_detection(files, tmp_path):
    for fmt in ("msr", "csv", "bvh"):
        assert detect_format(files[fmt]) == fmt
        # The same content without a telling extension is recognised by content.
        plain = tmp_path / f"noext_{fmt}"
        shutil.copy(files[fmt], plain)
        assert detect_format(plain) == fmt


def test_load_each_format(files):
    clip = files["clip"]
    msr = load_skeleton(str(files["msr"]))
    assert msr.joint_set is KINECT_V1 and msr.n_frames == clip.n_frames
    assert msr.lost_frames.tolist() == clip.lost_frames.tolist()
    ok = ~clip.lost_frames
    np.testing.assert_allclose(msr.positions[ok], clip.positions[ok], atol=1e-6)
    csv = load_skeleton(files["csv"], fmt="csv")
    np.testing.assert_allclose(csv.positions, clip.positions, atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(csv.times, clip.times)
    bvh = load_skeleton(files["bvh"], fmt="auto")
    assert bvh.meta["format"] == "bvh" and bvh.orientations is not None
    assert load_skeleton(files["bvh"], scale=1.0).meta["scale"] == 1.0


def test_demo_addresses():
    default = load_skeleton("demo://")
    assert default.n_frames == 600 and default.joint_set is KINECT_V1
    short = load_skeleton("demo://?seconds=4&seed=3")
    np.testing.assert_array_equal(short.positions, DemoPerformer(seed=3, seconds=4).clip().positions)
    clean = load_skeleton("demo://?seconds=2&noise=0&lost=0&glitches=0&fps=15")
    assert clean.n_frames == 30 and not clean.lost_frames.any()
    # A clip's source is an address that reproduces it.
    np.testing.assert_array_equal(load_skeleton(short.source).positions, short.positions)


@pytest.mark.parametrize("url,message", [
    ("demo://?tempo=3", "unknown demo option 'tempo'"),
    ("demo://?seconds=abc", "seconds='abc' is not a valid value"),
    ("demo://?glitches=maybe", "glitches='maybe'"),
    ("demo://?seconds=-1", "positive"),
    ("demo://walk", "a demo address is"),
])
def test_bad_demo_addresses(url, message):
    with pytest.raises(InputFormatError, match=message):
        load_skeleton(url)


def test_unknown_format_and_missing_file(tmp_path, files):
    odd = tmp_path / "notes.txt"
    odd.write_text("hello world\n")
    with pytest.raises(InputFormatError, match="unknown skeleton format") as info:
        load_skeleton(odd)
    assert info.value.path == str(odd)
    with pytest.raises(InputFormatError, match="unknown format 'fbx'"):
        load_skeleton(files["csv"], fmt="fbx")
    with pytest.raises(InputFormatError, match="file not found"):
        load_skeleton(tmp_path / "nope.bvh")
    with pytest.raises(InputFormatError, match="file not found"):
        load_skeleton(tmp_path / "nope.bvh", fmt="bvh")
    empty = tmp_path / "empty"
    empty.write_text("")
    with pytest.raises(InputFormatError, match="empty file"):
        load_skeleton(empty)


def test_forced_format_errors_name_the_line(files):
    # A BVH forced through the MSR reader fails on its first line, naming it.
    with pytest.raises(InputFormatError) as info:
        load_skeleton(files["bvh"], fmt="msr")
    assert info.value.line == 1 and info.value.path == str(files["bvh"])


def test_save_skeleton_formats(tmp_path, files):
    clip = files["clip"]
    save_skeleton(clip, tmp_path / "out_skeleton3D.txt")
    assert detect_format(tmp_path / "out_skeleton3D.txt") == "msr"
    bvh_clip = load_skeleton(files["bvh"])
    save_skeleton(bvh_clip, tmp_path / "copy.bvh")
    np.testing.assert_allclose(load_skeleton(tmp_path / "copy.bvh").positions, bvh_clip.positions, atol=1e-6)
    with pytest.raises(ValueError, match="no BVH hierarchy"):
        save_skeleton(clip, tmp_path / "demo.bvh")


@pytest.mark.needs_data
def test_real_msr_files_are_detected_by_content(msr_files):
    assert {detect_format(p) for p in msr_files} == {"msr"}
    clip = load_skeleton(str(msr_files[0]))
    assert clip.meta["format"] == "msr" and clip.joint_set is KINECT_V1

"""file:// and demo:// replay (pacing, looping, once), the registry's address errors, the source interface."""

from __future__ import annotations

import time

import numpy as np
import pytest

from core.demo import DemoPerformer
from core.io.formats import load_skeleton, save_skeleton
from core.sources import SourceError, open_source, parse_source
from core.sources.base import FrameBuffer, ReceivedFrame
from core.skeleton import SkeletonFrame
from core.joint_sets import KINECT_V1


def _collect(src, until, timeout=60.0):
    out = []
    end = time.monotonic() + timeout
    while time.monotonic() < end and not until(out):
        src.wait(0.05)
        out += src.drain()
    return out


def test_msr_file_replays_once_at_its_rate(msr_files):
    path = msr_files[0]
    clip = load_skeleton(path)
    rate = 8.0
    opened = time.monotonic()
    src = open_source(f"file://{path}?rate={rate}")
    try:
        got = _collect(src, lambda out: src.finished and not len(src.buffer))
    finally:
        src.close()
    assert len(got) == clip.n_frames and src.finished and src.error is None
    for i, g in enumerate(got):
        np.testing.assert_array_equal(g.frame.valid, clip.valid[i])
        np.testing.assert_array_equal(np.nan_to_num(g.frame.positions), np.nan_to_num(clip.positions[i]))
        assert g.frame.time == clip.times[i] and g.index == i
    # Paced, not dumped at once: no frame comes before its time at 8x, counted from before
    # the source started. A loaded machine can only make frames late: how late is not asserted.
    arrivals = np.array([g.received_at for g in got]) - opened
    due = (clip.times - clip.times[0]) / rate
    assert np.all(arrivals >= due)


def test_csv_file_loops_with_increasing_times(tmp_path):
    clip = DemoPerformer(seed=4, seconds=0.5, fps=30).clip()
    path = tmp_path / "take.csv"
    save_skeleton(clip, path)
    src = open_source(f"file://{path}?loop=1&rate=10")
    try:
        got = _collect(src, lambda out: len(out) >= 2 * clip.n_frames + 3)
    finally:
        src.close()
    assert not src.running
    times = np.array([g.frame.time for g in got])
    assert np.all(np.diff(times) > 0) and src.loops_done >= 2
    n = clip.n_frames
    np.testing.assert_allclose(np.nan_to_num(got[n].frame.positions), np.nan_to_num(clip.positions[0]), atol=1e-9)
    assert times[n] - times[n - 1] == pytest.approx(1 / 30, rel=1e-6)


def test_demo_source_is_the_default_and_loops():
    src = open_source("demo://?seconds=0.3&rate=10&seed=2")
    try:
        assert src.joint_set is KINECT_V1 and src.running
        got = _collect(src, lambda out: len(out) >= 25)
    finally:
        src.close()
    truth = DemoPerformer(seed=2, seconds=0.3).clip()
    np.testing.assert_array_equal(got[0].frame.positions, truth.positions[0])
    assert len(got) >= 25 > truth.n_frames
    with open_source("", start=True) as default:
        assert default.url == "demo://" and default.running
    assert not default.running


def test_demo_once_finishes():
    with open_source("demo://?seconds=0.2&rate=20&loop=0") as src:
        got = _collect(src, lambda out: src.finished and not len(src.buffer))
        assert len(got) == 6 and src.finished
        assert list(src.frames(timeout=0.1)) == []


@pytest.mark.parametrize("url, match", [
    ("nope://x", "unknown source scheme"),
    ("file://", "needs a path"),
    ("/definitely/missing/take.csv", "missing/take.csv"),
    ("file:///definitely/missing.txt?loop=maybe", "not a valid bool"),
    ("file:///x.txt?speed=2", "unknown option 'speed'"),
    ("demo://?bogus=1", "unknown demo option"),
    ("demo://?rate=0", "rate must be positive"),
    ("demo://host", "demo address"),
    ("udp://127.0.0.1:notaport", "not a number"),
    ("udp://127.0.0.1:99999", "outside 0..65535"),
    ("udp://127.0.0.1", "HOST:PORT"),
    ("udp://127.0.0.1:0?x=1", "unknown option"),
    ("demo://?loop=1&loop=0", "given twice"),
    ("://x", "not an address"),
])
def test_registry_errors_name_the_problem(url, match):
    with pytest.raises(SourceError, match=match):
        open_source(url)


def test_bad_file_content_names_the_file(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,head_x\n0,1\n")
    with pytest.raises(SourceError, match="bad.csv"):
        open_source(f"file://{bad}")


def test_parse_source_forms():
    a = parse_source("file:///tmp/a b.csv?loop=1")
    assert a.path == "/tmp/a b.csv" and a.query == {"loop": "1"}
    assert parse_source("rel/dir/x.txt").path == "rel/dir/x.txt"
    assert parse_source("osc://0.0.0.0:7000?format=nimate").host_port() == ("0.0.0.0", 7000)


def test_frame_buffer_latest_drain_overflow():
    buf = FrameBuffer(capacity=3)
    frame = SkeletonFrame(KINECT_V1, 0.0, np.zeros((20, 3)), np.ones(20, bool))
    for i in range(5):
        buf.push(ReceivedFrame(frame, float(i), i))
    assert buf.overflow == 2 and buf.latest().index == 4
    assert [r.index for r in buf.drain()] == [2, 3, 4]
    assert buf.drain() == [] and buf.latest().index == 4
    assert not buf.wait(0.01)


def test_a_bad_demo_option_names_the_address_once():
    with pytest.raises(SourceError) as info:
        open_source("demo://?nope=1")
    assert str(info.value) == ("demo://?nope=1: unknown demo option 'nope'; known: seconds, seed, fps, noise, "
                               "lost, glitches")

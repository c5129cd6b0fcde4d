"""Autosave of recordings in progress, and their recovery, including after a real SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from core.io.library import RecordingAutosaver, recover
from core.io.msr import read_msr
from tests.test_library_support import assert_arrays_identical

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def clip(msr_files):
    return read_msr(msr_files[12])


def _feed(saver: RecordingAutosaver, clip, start: int, stop: int) -> None:
    for i in range(start, stop):
        saver.append(clip.frame(i))


def test_flushed_frames_are_recovered_exactly(clip, tmp_path):
    saver = RecordingAutosaver(tmp_path, clip.joint_set, interval_s=3600, name="take 1")
    _feed(saver, clip, 0, 20)
    assert saver.n_unsaved == 20 and recover(tmp_path)[0].clip.n_frames == 0
    assert saver.flush() == 20
    _feed(saver, clip, 20, clip.n_frames)
    saver.flush()
    found = recover(tmp_path)
    assert len(found) == 1 and found[0].name == "take 1" and not found[0].problems
    got = found[0].clip
    for attr in ("times", "positions", "valid"):
        assert_arrays_identical(getattr(got, attr), getattr(clip, attr), attr)
    assert_arrays_identical(saver.clip().positions, clip.positions, "in-memory clip")
    saver.discard()
    assert recover(tmp_path) == []


def test_interval_triggers_writes_and_damage_ends_the_clip(clip, tmp_path):
    saver = RecordingAutosaver(tmp_path, clip.joint_set, interval_s=0.01)
    for i in range(10):
        saver.append(clip.frame(i))
        time.sleep(0.015)
    chunks = sorted(saver.session_dir.glob("chunk-*.upgchunk"))
    assert len(chunks) >= 5  # every append after the interval wrote a chunk
    saver.stop()
    assert recover(tmp_path)[0].clip.n_frames == 10
    # A damaged chunk: the frames before it survive, it and later ones are reported.
    victim = chunks[2]
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    found = recover(tmp_path)[0]
    kept = found.clip.n_frames
    assert 0 < kept < 10 and len(found.problems) == 1 and victim.name in found.problems[0]
    assert_arrays_identical(found.clip.positions, clip.positions[:kept], "prefix")
    with pytest.raises(ValueError, match="does not follow"):
        saver.append(clip.frame(0))


def test_failed_writes_keep_frames_and_report(clip, tmp_path):
    saver = RecordingAutosaver(tmp_path / "auto", clip.joint_set, interval_s=3600)
    _feed(saver, clip, 0, 8)
    hidden = tmp_path / "hidden"
    saver.session_dir.rename(hidden)  # the folder vanished (unplugged drive, cleanup script)
    assert saver.flush() == 0 and "autosave failed" in saver.last_error and saver.n_unsaved == 8
    _feed(saver, clip, 8, 10)  # recording goes on
    hidden.rename(saver.session_dir)
    assert saver.flush() == 10 and saver.last_error is None
    assert recover(tmp_path / "auto")[0].clip.n_frames == 10


def test_background_thread_saves_when_frames_stop(clip, tmp_path):
    saver = RecordingAutosaver(tmp_path, clip.joint_set, interval_s=0.05)
    saver.start()
    try:
        _feed(saver, clip, 0, 5)
        deadline = time.monotonic() + 10
        while saver.n_unsaved and time.monotonic() < deadline:
            time.sleep(0.01)
        assert saver.n_unsaved == 0
    finally:
        saver.stop()
    assert recover(tmp_path)[0].clip.n_frames == 5


CHILD = """
import sys, time
from core.io.library import RecordingAutosaver
from core.io.msr import read_msr
clip = read_msr(sys.argv[1])
saver = RecordingAutosaver(sys.argv[2], clip.joint_set, interval_s=0.1, name="live take")
saved = 0
for k in range(100000):
    frame = clip.frame(k % clip.n_frames)
    saver.append_arrays(k / 100.0, frame.positions, frame.valid)
    if saver.n_unsaved == 0:
        saved = saver.n_frames
        print(saved, flush=True)
    time.sleep(0.002)
"""


def test_recording_survives_sigkill(msr_files, clip, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(msr_files[12]), str(tmp_path)],
                             stdout=subprocess.PIPE, cwd=REPO, env=env, text=True)
    reported = []
    try:
        while len(reported) < 5:  # five autosaves reported, then kill mid-recording
            line = child.stdout.readline()
            assert line, "recorder ended early"
            reported.append(int(line))
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
        child.stdout.close()
    found = recover(tmp_path)
    assert len(found) == 1 and found[0].name == "live take" and not found[0].problems
    got = found[0].clip
    # Everything reported saved is there, bit for bit, and frames keep their order.
    assert got.n_frames >= reported[-1]
    idx = np.arange(got.n_frames) % clip.n_frames
    assert_arrays_identical(got.positions, clip.positions[idx], "positions")
    assert_arrays_identical(got.times, np.arange(got.n_frames) / 100.0, "times")

"""Recorder and ``python -m core record``: lost spans marked, autosave, CSV and library output."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from core.demo import DemoPerformer
from core.io.formats import load_skeleton
from core.sources import open_source
from core.sources.recorder import Recorder, RecordError, lost_spans, save_recording

ROOT = Path(__file__).resolve().parent.parent


def _wait(predicate, timeout: float = 30.0) -> bool:
    """Until ``predicate()``; the generous timeout only bounds a failure on a loaded machine."""
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


def test_lost_spans_helper():
    t = np.arange(8) / 10.0
    lost = np.array([0, 1, 1, 0, 0, 1, 0, 1], bool)
    assert lost_spans(t, lost) == [[t[1], t[2]], [t[5], t[5]], [t[7], t[7]]]


def test_udp_recording_marks_lost_tracking_and_silence(tmp_path):
    clip = DemoPerformer(seed=1, seconds=2.0, lost_rate=0.0).clip()
    src = open_source("udp://127.0.0.1:0")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rec = Recorder(src, autosave_dir=tmp_path / "autosave", autosave_interval_s=0.2, name="take")
    rec.start()
    try:
        def send(i, seq, lost=False):
            doc = {"seq": seq, "valid": False} if lost else {
                "seq": seq, "joints": {n: clip.positions[i, j].tolist() for j, n in enumerate(clip.joint_set.joints)}}
            sock.sendto(json.dumps(doc).encode(), src.bound)
            time.sleep(1 / 60)
        for k in range(20):
            send(k, k)
        for k in range(20, 26):
            send(k, k, lost=True)        # the tracker reports the person lost
        for k in range(26, 40):
            send(k, k)
        # Silence: no packets at all, three times the recorder's gap (a late arrival of
        # frame 39 on a loaded machine must not shorten it below the gap).
        time.sleep(3 * rec.gap_s)
        for k in range(40, 50):
            send(k, k)
        # Stop once the last frame is in, not after a guessed time: a frame still in the
        # source's buffer when stop() comes is not recorded.
        assert _wait(lambda: rec.n_frames == 50 + 1)
        out = rec.stop()
    finally:
        sock.close()
        src.close()
    assert out.n_frames == 50 + 1        # + the lost frame marking the silence
    assert out.meta["lost_frames"][:6] == list(range(20, 26))
    spans = out.meta["lost_spans"]
    assert len(spans) == 2 and out.meta["silent_gaps"] == 1
    assert spans[0][0] == pytest.approx(out.times[20]) and spans[0][1] == pytest.approx(out.times[25])
    assert spans[1][0] == pytest.approx(out.times[40])
    assert np.all(np.diff(out.times) > 0) and out.times[0] == 0.0
    np.testing.assert_array_equal(out.positions[0], clip.positions[0])
    assert out.lost_frames.sum() == 7
    # The autosave copy holds the same frames, and is removed once saved.
    from core.io.library.autosave import recover

    rec_back = recover(tmp_path / "autosave")
    assert len(rec_back) == 1 and rec_back[0].clip.n_frames == out.n_frames
    where = save_recording(out, str(tmp_path / "take.csv"))
    rec.discard_autosave()
    assert recover(tmp_path / "autosave") == []
    back = load_skeleton(where)
    np.testing.assert_array_equal(back.valid, out.valid)


def test_save_errors(tmp_path):
    clip = DemoPerformer(seed=1, seconds=0.5).clip()
    with pytest.raises(RecordError, match="BVH output needs"):
        save_recording(clip, str(tmp_path / "x.bvh"))
    with pytest.raises(RecordError, match="unknown output type"):
        save_recording(clip, str(tmp_path / "x.json"))
    rec = Recorder(open_source("udp://127.0.0.1:0"))
    rec.start()
    try:
        with pytest.raises(RecordError, match="nothing was recorded from udp://"):
            rec.stop()
    finally:
        rec.source.close()


def test_cli_record_into_library_and_csv(tmp_path):
    lib = tmp_path / "motions.upglib"
    r = subprocess.run([sys.executable, "-m", "core", "record", "--source", "demo://?seconds=1&rate=4&loop=0",
                        "--seconds", "5", "-o", f"{lib}::drum"], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "30 frames" in r.stdout and f"{lib}::drum" in r.stdout
    assert "cannot be learned as one motion" not in r.stdout
    long_take = subprocess.run([sys.executable, "-m", "core", "record", "--source", "demo://?seconds=1&rate=4&loop=0",
                                "--seconds", "130", "-o", str(tmp_path / "long.csv")], cwd=ROOT, capture_output=True,
                               text=True, timeout=300)       # the finite source ends the take after 1 s
    assert long_take.returncode == 0 and "more than 120 s is recorded but cannot be learned" in long_take.stdout
    from core.io.library.library import Library

    motion = Library.load(lib).get("drum")
    assert motion.recording.n_frames == 30 and "human" in motion.trajectories
    assert motion.recording.meta["lost_spans"] == [] and motion.recording.meta["source_url"].startswith("demo://")
    r = subprocess.run([sys.executable, "-m", "core", "record", "--source", "nope://", "--seconds", "1",
                        "-o", str(tmp_path / "x.csv")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "unknown source scheme" in r.stderr


def test_silence_at_the_end_is_a_lost_span():
    src = open_source("udp://127.0.0.1:0")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rec = Recorder(src, gap_s=0.5).start()
    try:
        for k in range(5):
            sock.sendto(json.dumps({"seq": k, "joints": {"head": [0, 1, 2]}}).encode(), src.bound)
            time.sleep(0.01)
        assert _wait(lambda: rec.n_frames == 5)
        time.sleep(3 * rec.gap_s)          # the silence at the end (the behaviour under test)
        out = rec.stop()
    finally:
        sock.close()
        src.close()
    assert out.n_frames == 6 and out.lost_frames[-1] and not out.lost_frames[:-1].any()
    assert len(out.meta["lost_spans"]) == 1 and out.meta["silent_gaps"] == 1


def test_cli_record_checks_the_output_first_and_never_loses_a_take(tmp_path):
    def record(out: str, seconds: str = "5") -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "core", "record", "--source", "demo://?seconds=1&rate=4&loop=0",
                               "--seconds", seconds, "-o", out], cwd=tmp_path, capture_output=True, text=True,
                              timeout=300, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})

    # Refused before recording (nothing is performed for nothing).
    for out, message in ((str(tmp_path / "x.bvh"), "BVH needs joint rotations"),
                         (f"{tmp_path / 'none' / 'x.upglib'}::a", "does not exist"),
                         (str(tmp_path / "x.json"), "write .csv")):
        r = record(out, "30")
        assert r.returncode == 2 and message in r.stderr and "recording demo://" not in r.stdout, r.stderr
    # A library that turns out unreadable at save time: the take goes to a CSV beside it, and is complete.
    bad = tmp_path / "broken.upglib"
    bad.write_bytes(b"not a library")
    r = record(f"{bad}::drum")
    assert r.returncode == 2 and "not a motion library" in r.stderr and "the take was kept in" in r.stderr
    kept = Path(r.stderr.split("the take was kept in ")[1].split(" (")[0])
    assert kept.parent == tmp_path and kept.name.startswith("drum-unsaved-")
    assert load_skeleton(kept).n_frames == 30 and bad.read_bytes() == b"not a library"
    assert f"library {bad} add {kept}" in r.stderr

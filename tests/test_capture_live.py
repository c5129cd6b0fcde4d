"""Live path specifics: pitch continuity across the cut, agreement with the recorded path."""

from __future__ import annotations

import numpy as np

from core.capture.angles import COL
from core.capture.live import LiveAngleTracker
from core.joint_sets import KINECT_V1
from core.skeleton import SkeletonFrame
from tests.test_capture_angles import pose_positions


def _frames(pitches, fps: float = 30.0):
    for i, p in enumerate(pitches):
        pos = pose_positions({"left": (5.0, 5.0, 5.0), "right": (float(p), 10.0, 20.0)})
        yield SkeletonFrame(KINECT_V1, i / fps, pos, np.ones(20, bool))


def test_live_pitch_stays_continuous_across_the_cut() -> None:
    # The arm swings backwards past -90, where one-frame pitch jumps to +270.
    true = np.concatenate([np.linspace(-40, -110, 15), np.linspace(-110, -40, 15)])
    tracker = LiveAngleTracker(KINECT_V1, min_cutoff=200.0, beta=0.0)  # nearly a pass-through
    out = np.array([tracker.update(f)[COL["right_shoulder_pitch"]] for f in _frames(true)])
    assert np.abs(np.diff(out)).max() < 15.0
    np.testing.assert_allclose(out, true, atol=3.0)


def test_live_pitch_overhead_reads_past_180() -> None:
    true = np.linspace(150, 200, 20)
    tracker = LiveAngleTracker(KINECT_V1, min_cutoff=200.0, beta=0.0)
    out = np.array([tracker.update(f)[COL["right_shoulder_pitch"]] for f in _frames(true)])
    np.testing.assert_allclose(out, true, atol=3.0)


def test_live_filter_smooths_jitter_without_losing_the_pose() -> None:
    rng = np.random.default_rng(4)
    tracker = LiveAngleTracker(KINECT_V1)
    outs, raws = [], []
    for i in range(120):
        pos = pose_positions({"left": (30.0, 10.0, 40.0), "right": (60.0, 15.0, 50.0)})
        pos = pos + rng.normal(scale=0.01, size=pos.shape)
        f = SkeletonFrame(KINECT_V1, i / 30.0, pos, np.ones(20, bool))
        outs.append(tracker.update(f))
        raws.append(tracker._angles(pos))
    outs, raws = np.array(outs)[30:], np.array(raws)[30:]
    c = COL["right_elbow"]
    assert np.std(outs[:, c]) < 0.5 * np.std(raws[:, c])
    assert abs(np.mean(outs[:, c]) - 50.0) < 2.0

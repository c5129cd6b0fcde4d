"""Against the demo performer's ground truth: recorded path and live path."""

from __future__ import annotations

import numpy as np
import pytest

from core.capture.angles import COL
from core.capture.live import LiveAngleTracker
from core.capture.pipeline import clip_to_angles
from core.demo import DemoPerformer
from core.skeleton import SkeletonFrame

ARM_AND_LEAN = [COL[n] for n in ("left_shoulder_pitch", "left_shoulder_roll", "left_elbow",
                                 "right_shoulder_pitch", "right_shoulder_roll", "right_elbow", "torso_lean")]


@pytest.fixture(scope="module", params=[0, 1])
def performer(request) -> DemoPerformer:
    return DemoPerformer(seed=request.param)


def test_recorded_path_matches_ground_truth(performer: DemoPerformer) -> None:
    clip, truth = performer.clip(), performer.true_angles()
    traj = clip_to_angles(clip)
    err = np.abs(traj.angles[:, ARM_AND_LEAN] - truth.angles[:, ARM_AND_LEAN])
    assert traj.valid[:, ARM_AND_LEAN].all()  # every lost frame is short and gets filled
    assert np.median(err) < 1.5
    assert np.percentile(err, 99) < 5.0
    assert err.max() < 8.0  # including the lost frames and the wrist glitches


def test_demo_glitches_and_lost_frames_are_flagged(performer: DemoPerformer) -> None:
    clip, truth = performer.clip(), performer.true_angles()
    traj = clip_to_angles(clip)
    raw = clip_to_angles(clip, smooth=False, repair=False)
    for i in clip.meta["lost_frames"]:
        assert traj.repaired[i, ARM_AND_LEAN].all()
    n_repaired_glitches = 0
    for g in clip.meta["glitches"]:
        c = COL[g["joint"].split("_")[0] + "_elbow"]
        frames = slice(g["start"], g["start"] + g["frames"])
        if traj.repaired[frames, c].all():
            n_repaired_glitches += 1
        else:
            # A wrist jump along the forearm barely moves the elbow angle: harmless, left alone.
            assert np.abs(raw.angles[frames, c] - truth.angles[frames, c]).max() < 10.0, g
    assert n_repaired_glitches >= 1
    # Nothing else is flagged: repairs are the glitches and the lost frames.
    expected = set(int(i) for i in clip.meta["lost_frames"])
    for g in clip.meta["glitches"]:
        expected.update(range(g["start"], g["start"] + g["frames"]))
    assert set(np.flatnonzero(traj.repaired.any(axis=1)).tolist()) <= expected


def test_smoothing_brings_the_angles_closer_to_the_truth(performer: DemoPerformer) -> None:
    clip, truth = performer.clip(), performer.true_angles()
    rough = clip_to_angles(clip, smooth=False)
    smooth = clip_to_angles(clip)
    e_rough = np.abs(rough.angles[:, ARM_AND_LEAN] - truth.angles[:, ARM_AND_LEAN])
    e_smooth = np.abs(smooth.angles[:, ARM_AND_LEAN] - truth.angles[:, ARM_AND_LEAN])
    assert np.mean(e_smooth) < 0.7 * np.mean(e_rough)


def test_live_tracker_matches_ground_truth(performer: DemoPerformer) -> None:
    clip, truth = performer.clip(), performer.true_angles()
    tracker = LiveAngleTracker(clip.joint_set)
    out = np.array([tracker.update(f) for f in performer.frames()])
    lost = np.asarray(clip.meta["lost_frames"], dtype=int)
    assert np.isnan(out[lost]).all()  # a lost frame gives no angles
    ok = np.ones(clip.n_frames, bool)
    ok[lost] = False
    err = np.abs(out[ok][:, ARM_AND_LEAN] - truth.angles[ok][:, ARM_AND_LEAN])
    assert np.median(err) < 2.0 and np.percentile(err, 99) < 10.0
    # The wrist glitches are held, not followed: the elbow never jumps by the glitch's size.
    for g in clip.meta["glitches"]:
        side = g["joint"].split("_")[0]
        c = COL[f"{side}_elbow"]
        frames = range(g["start"], g["start"] + g["frames"])
        assert max(abs(out[i, c] - truth.angles[i, c]) for i in frames) < 10.0


def test_live_tracker_flags_held_angles_and_restarts_after_a_long_gap() -> None:
    performer = DemoPerformer(seed=0, lost_rate=0.0, glitches=False)
    clip = performer.clip()
    tracker = LiveAngleTracker(clip.joint_set, max_jump_deg=30.0)
    for i in range(100):
        tracker.update(clip.frame(i))
    steady = tracker.update(clip.frame(100))
    # Throw the right wrist far away for one frame: the elbow is held and flagged.
    frame = clip.frame(101)
    frame.positions[clip.joint_set.index("right_wrist")] += [0.0, 0.4, 0.0]
    held = tracker.update(frame)
    c = COL["right_elbow"]
    assert tracker.held[c] and tracker.valid[c] and held[c] == pytest.approx(steady[c], abs=5.0)
    assert not tracker.held[COL["left_elbow"]]
    # After a gap longer than reset_after_s, the filters start afresh from the new pose.
    later = clip.frame(300)
    later.time = clip.frame(101).time + 2.0
    restarted = tracker.update(later)
    fresh = LiveAngleTracker(clip.joint_set).update(later)
    np.testing.assert_allclose(restarted, fresh, equal_nan=True)
    lost = SkeletonFrame(clip.joint_set, later.time + 0.03, np.full((20, 3), np.nan), np.zeros(20, bool))
    assert np.isnan(tracker.update(lost)).all() and not tracker.valid.any()
    names = tracker.angles_dict(restarted)
    assert names["right_elbow"] == pytest.approx(restarted[c])

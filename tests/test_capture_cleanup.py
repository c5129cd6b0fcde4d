"""Glitch detection and repair: injected glitches, gaps, real motion left alone."""

from __future__ import annotations

import numpy as np
import pytest

from core.capture.angles import COL
from core.capture.cleanup import (CleanupSettings, bone_glitches, fill_gaps, segment_medians,
                                  spike_glitches)
from core.capture.pipeline import clip_to_angles, clips_to_angles
from core.joint_sets import KINECT_V1
from core.skeleton import SkeletonClip
from tests.test_capture_angles import J, pose_positions

FPS = 30.0


def waving_clip(n: int = 90, fps: float = FPS) -> tuple[SkeletonClip, np.ndarray]:
    """Right arm waving at 1 Hz (pitch 100 +- 30, elbow 60 +- 25); returns the clip and true angles."""
    t = np.arange(n) / fps
    pitch = 100.0 + 30.0 * np.sin(2 * np.pi * t)
    elbow = 60.0 + 25.0 * np.sin(2 * np.pi * t + 0.5)
    pos = np.stack([pose_positions({"left": (5.0, 8.0, 10.0), "right": (p, 20.0, e)}) for p, e in zip(pitch, elbow)])
    truth = np.stack([pitch, elbow], axis=1)
    return SkeletonClip(KINECT_V1, t, pos, np.ones(pos.shape[:2], bool), source="synthetic"), truth


def test_injected_wrist_glitch_is_repaired_and_flagged() -> None:
    clip, truth = waving_clip()
    # The tracker loses the wrist for 3 frames and drops it onto the elbow region
    # (elbow angle jumps by ~100 degrees, forearm length collapses).
    start = 40
    for i in range(start, start + 3):
        el = clip.positions[i, J["right_elbow"]]
        sh = clip.positions[i, J["right_shoulder"]]
        clip.positions[i, J["right_wrist"]] = el + 0.9 * (sh - el) * 0.3
    raw = clip_to_angles(clip, smooth=False, repair=False)
    assert np.abs(raw.column("right_elbow")[start:start + 3] - truth[start:start + 3, 1]).min() > 60
    fixed = clip_to_angles(clip, smooth=False)
    c = COL["right_elbow"]
    assert fixed.repaired[start:start + 3, c].all()
    assert not fixed.repaired[:start - 1, c].any() and not fixed.repaired[start + 4:, c].any()
    assert fixed.valid[:, c].all()
    np.testing.assert_allclose(fixed.column("right_elbow")[start:start + 3], truth[start:start + 3, 1], atol=6.0)
    # Angles that do not use the wrist are untouched.
    assert not fixed.repaired[:, COL["right_shoulder_pitch"]].any()


def test_spike_without_bone_evidence_is_caught_too() -> None:
    x = np.full((30, 1), 40.0) + np.linspace(0, 10, 30)[:, None]
    x[12:14, 0] -= 100.0  # drops by 100 degrees for 2 frames, then returns
    flags = spike_glitches(x, 40.0, 3)[:, 0]
    assert flags[12:14].all() and flags.sum() == 2


def test_fast_real_motion_is_not_a_glitch() -> None:
    # A 120-degree swing within 4 frames that does not come back (e.g. a punch).
    x = np.concatenate([np.full(10, 10.0), np.linspace(10, 130, 5), np.full(10, 130.0)])[:, None]
    assert not spike_glitches(x, 40.0, 3).any()
    # A 1 Hz, +-60 degree wave at 15 fps: extreme but real, not flagged.
    t = np.arange(45) / 15.0
    wave = (90 + 60 * np.sin(2 * np.pi * t))[:, None]
    assert not spike_glitches(wave, 40.0, 3).any()


def test_spikes_never_bridge_two_stacked_clips() -> None:
    x = np.concatenate([np.full(10, 0.0), [100.0], np.full(10, 0.0)])[:, None]
    # Frame 10 would be a spike in one clip; as the first frame of a second clip it has no left neighbour.
    segment = np.repeat([0, 1], [10, 11])
    assert spike_glitches(x, 40.0, 3)[10, 0]
    assert not spike_glitches(x, 40.0, 3, segment)[10, 0]


def test_bone_length_change_poisons_only_the_angles_that_use_the_bone() -> None:
    clip, _ = waving_clip(40)
    el = clip.positions[20, J["left_elbow"]]
    clip.positions[20, J["left_wrist"]] = el + 2.0 * (clip.positions[20, J["left_wrist"]] - el)
    flags = bone_glitches(clip.positions, KINECT_V1, 0.35)
    assert flags[20, COL["left_elbow"]] and flags.sum() == 1


def test_short_gap_is_interpolated_long_gap_stays_invalid() -> None:
    clip, truth = waving_clip(120)
    clip.valid[30:33] = False  # 0.1 s: filled
    clip.valid[60:80] = False  # 0.67 s: too long
    clip = SkeletonClip(clip.joint_set, clip.times, clip.positions, clip.valid, source="gaps")
    traj = clip_to_angles(clip, smooth=False)
    c = COL["right_shoulder_pitch"]
    assert traj.repaired[30:33, c].all() and traj.valid[30:33, c].all()
    np.testing.assert_allclose(traj.angles[30:33, c], truth[30:33, 0], atol=3.0)
    assert not traj.valid[60:80].any() and np.isnan(traj.angles[60:80]).all()
    assert not traj.repaired[60:80].any()
    assert traj.meta["lost_frames"] == 23 and traj.meta["repaired_frames"] == 3
    # Smoothing never leaks into the open gap or across it.
    smooth = clip_to_angles(clip)
    assert np.isnan(smooth.angles[60:80]).all() and np.isfinite(smooth.angles[80:, c]).all()


def test_fill_gaps_at_the_edges_holds_the_nearest_value() -> None:
    t = np.arange(10) / 30.0
    v = np.arange(10, dtype=float)
    bad = np.zeros(10, bool)
    bad[:2] = True
    bad[-3:] = True
    out, filled = fill_gaps(t, v, bad, 0.2)
    np.testing.assert_array_equal(out, [2, 2, 2, 3, 4, 5, 6, 6, 6, 6])
    assert filled.tolist() == [True, True] + [False] * 5 + [True] * 3
    out, filled = fill_gaps(t, v, bad, 0.05)  # edges longer than the limit stay open
    assert np.isnan(out[:2]).all() and np.isnan(out[-3:]).all() and not filled.any()


def test_repair_can_be_switched_off() -> None:
    clip, _ = waving_clip(40)
    clip.valid[10] = False
    clip = SkeletonClip(clip.joint_set, clip.times, clip.positions, clip.valid)
    traj = clip_to_angles(clip, repair=False, smooth=False)
    assert not traj.repaired.any() and not traj.valid[10].any()


def test_segment_medians_match_nanmedian() -> None:
    rng = np.random.default_rng(1)
    v = rng.normal(size=(60, 3))
    v[rng.random(v.shape) < 0.2] = np.nan
    v[10:15, 1] = np.nan
    bounds = np.array([0, 3, 10, 15, 16, 60])
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        ref = np.array([np.nanmedian(v[a:b], axis=0) for a, b in zip(bounds[:-1], bounds[1:])])
    np.testing.assert_allclose(segment_medians(v, bounds), ref, equal_nan=True)


def test_batched_clips_equal_clip_by_clip() -> None:
    clips = []
    for n, lost in ((40, [5]), (90, []), (12, [0, 1]), (3, [])):
        c, _ = waving_clip(n)
        c.valid[lost] = False
        clips.append(SkeletonClip(c.joint_set, c.times, c.positions, c.valid, source=f"clip{n}"))
    empty = SkeletonClip(KINECT_V1, np.zeros(0), np.zeros((0, 20, 3)), np.zeros((0, 20), bool), source="empty")
    clips.insert(1, empty)
    clips.append(empty)
    together = clips_to_angles(clips)
    assert [t.n_frames for t in together] == [c.n_frames for c in clips]
    for c, t in zip(clips, together):
        alone = clip_to_angles(c)
        np.testing.assert_array_equal(alone.valid, t.valid)
        np.testing.assert_array_equal(alone.repaired, t.repaired)
        np.testing.assert_allclose(alone.angles, t.angles, equal_nan=True, atol=1e-9)
        assert t.source == c.source


def test_settings_change_what_counts_as_a_glitch() -> None:
    x = np.array([0.0, 0.0, 30.0, 0.0, 0.0])[:, None]
    assert not spike_glitches(x, CleanupSettings().spike_deg, 3).any()
    assert spike_glitches(x, 20.0, 3)[2, 0]

"""The built-in demo performer: length, rate, imperfections, determinism, ground truth."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from core.demo import DemoPerformer, demo_clip
from core.joint_sets import KINECT_V1
from core.trajectory import HUMAN_ANGLES


def _angles_from_positions(pos: np.ndarray) -> dict[str, np.ndarray]:
    """Recompute arm angles from positions with the conventions in core.demo's docstring."""
    j = KINECT_V1.index
    up = pos[:, j("neck")] - pos[:, j("hip_center")]
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    left = pos[:, j("left_shoulder")] - pos[:, j("right_shoulder")]
    left -= np.sum(left * up, axis=1, keepdims=True) * up
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    fwd = np.cross(left, up)
    out = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        a = pos[:, j(f"{side}_elbow")] - pos[:, j(f"{side}_shoulder")]
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        w = pos[:, j(f"{side}_wrist")] - pos[:, j(f"{side}_elbow")]
        w /= np.linalg.norm(w, axis=1, keepdims=True)
        out[f"{side}_shoulder_pitch"] = np.degrees(np.arctan2(np.sum(a * fwd, 1), -np.sum(a * up, 1)))
        out[f"{side}_shoulder_roll"] = np.degrees(np.arcsin(np.clip(sign * np.sum(a * left, 1), -1, 1)))
        out[f"{side}_elbow"] = np.degrees(np.arccos(np.clip(np.sum(a * w, 1), -1, 1)))
    out["torso_lean"] = np.degrees(np.arccos(np.clip(up[:, 1], -1, 1)))
    return out


def test_default_clip_has_stated_length_rate_and_layout():
    clip = DemoPerformer(seed=0).clip()
    assert clip.joint_set is KINECT_V1
    assert clip.n_frames == 600
    assert clip.frame_rate == pytest.approx(30.0)
    assert clip.duration == pytest.approx(599 / 30)
    assert clip.source.startswith("demo://")
    json.dumps(clip.meta)  # JSON-safe, so the motion library can store demo recordings


def test_lost_frames_are_about_half_a_percent_and_all_invalid():
    clip = DemoPerformer(seed=3).clip()
    lost = np.flatnonzero(clip.lost_frames)
    assert lost.tolist() == clip.meta["lost_frames"]
    assert 1 <= lost.size <= 6  # ~0.5 % of 600
    assert np.all(np.isnan(clip.positions[lost]))
    # Every other frame has all 20 joints.
    assert clip.valid[~clip.lost_frames].all()


def test_seeded_determinism_and_seed_dependence():
    a, b = DemoPerformer(seed=7).clip(), DemoPerformer(seed=7).clip()
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.valid, b.valid)
    c = DemoPerformer(seed=8).clip()
    assert not np.allclose(np.nan_to_num(a.positions), np.nan_to_num(c.positions))


def test_camera_frame_matches_msr_conventions():
    clip = DemoPerformer(seed=1).clip()
    pos = np.nanmedian(clip.positions, axis=0)
    j = KINECT_V1.index
    assert 2.2 < pos[j("hip_center"), 2] < 2.8  # about 2.5 m from the sensor
    assert pos[j("head"), 1] > pos[j("neck"), 1] > pos[j("hip_center"), 1] > pos[j("left_knee"), 1]
    # Facing the sensor: anatomical left is at camera -x, and cross(left - right, up) points at the sensor (-z).
    left_minus_right = pos[j("left_shoulder")] - pos[j("right_shoulder")]
    assert left_minus_right[0] < 0
    assert np.cross(left_minus_right, [0.0, 1.0, 0.0])[2] < 0


def test_bone_lengths_are_constant_up_to_noise():
    clip = DemoPerformer(seed=2, noise_m=0.0, glitches=False).clip()
    ok = ~clip.lost_frames
    for child, parent in enumerate(KINECT_V1.parents):
        if parent < 0:
            continue
        length = np.linalg.norm(clip.positions[ok, child] - clip.positions[ok, parent], axis=1)
        assert np.ptp(length) < 1e-9, KINECT_V1.joints[child]


def test_true_angles_are_what_the_positions_show():
    perf = DemoPerformer(seed=4, noise_m=0.0, glitches=False, lost_rate=0.0)
    truth = perf.true_angles()
    assert truth.joints == HUMAN_ANGLES
    np.testing.assert_array_equal(truth.times, perf.clip().times)
    measured = _angles_from_positions(perf.clip().positions)
    for name, values in measured.items():
        np.testing.assert_allclose(values, truth.column(name), atol=1e-6, err_msg=name)


def test_noise_is_about_a_centimetre():
    noisy = DemoPerformer(seed=5, glitches=False).clip()
    clean = DemoPerformer(seed=5, glitches=False, noise_m=0.0).clip()
    err = np.linalg.norm(noisy.positions - clean.positions, axis=2)
    assert 0.006 < np.nanmean(err) < 0.015


def test_script_rests_raises_drums_with_tempo_changes_and_lowers():
    truth = DemoPerformer(seed=0).true_angles()
    pitch = truth.column("right_shoulder_pitch")
    t = truth.times
    assert pitch[t < 1.9].max() < 10  # rest, arms hanging
    assert pitch[t > 18.1].max() < 10  # rest again
    drum = (t > 5) & (t < 15)
    assert pitch[drum].max() - pitch[drum].min() > 20  # rhythmic, tens of degrees
    # Tempo per third of the drumming (4-8, 8-12, 12-16 s), from the spacing of upward mean crossings.
    elbow = truth.column("right_elbow") - 55.0

    def tempo(lo: float, hi: float) -> float:
        sel = (t[:-1] >= lo) & (t[:-1] < hi) & (elbow[:-1] < 0) & (elbow[1:] >= 0)
        at = t[:-1][sel]
        assert at.size >= 3, (lo, hi)
        return (at.size - 1) / (at[-1] - at[0])

    assert tempo(4.0, 8.0) == pytest.approx(0.8, abs=0.05)
    assert tempo(8.4, 12.0) == pytest.approx(1.2, abs=0.05)
    assert tempo(12.4, 16.0) == pytest.approx(1.0, abs=0.05)


def test_wrist_glitches_jump_for_two_or_three_frames():
    perf = DemoPerformer(seed=6)
    noisy = perf.clip()
    clean = DemoPerformer(seed=6, glitches=False).clip()
    glitches = noisy.meta["glitches"]
    assert len(glitches) == 2  # one per 10 s
    for g in glitches:
        assert g["frames"] in (2, 3) and g["joint"].endswith("_wrist")
        j = KINECT_V1.index(g["joint"])
        frames = range(g["start"], g["start"] + g["frames"])
        jump = np.linalg.norm(noisy.positions[list(frames), j] - clean.positions[list(frames), j], axis=1)
        assert np.all(jump > 0.1)
        after = g["start"] + g["frames"]
        assert np.linalg.norm(noisy.positions[after, j] - clean.positions[after, j]) < 0.05


def test_frames_generator_yields_the_clip_and_loops():
    perf = DemoPerformer(seed=0, seconds=2.0)
    clip = perf.clip()
    frames = list(perf.frames())
    assert len(frames) == clip.n_frames
    np.testing.assert_array_equal(frames[10].positions, clip.positions[10])
    assert frames[10].time == clip.times[10]
    looped = list(itertools.islice(perf.frames(loop=True), 2 * clip.n_frames + 1))
    times = np.array([f.time for f in looped])
    assert np.all(np.diff(times) > 0)
    assert np.diff(times)[clip.n_frames - 1] == pytest.approx(1 / 30)


def test_realtime_frames_are_paced():
    import time

    perf = DemoPerformer(seed=0, seconds=0.5, fps=20.0)
    start = time.monotonic()
    n = sum(1 for _ in perf.frames(realtime=True))
    assert n == 10
    assert time.monotonic() - start >= 9 / 20.0 - 0.01


def test_other_lengths_scale_the_script_and_bad_arguments_fail():
    clip = demo_clip(seconds=5.0, seed=1, fps=15.0)
    assert clip.n_frames == 75 and clip.frame_rate == pytest.approx(15.0)
    with pytest.raises(ValueError):
        DemoPerformer(seconds=0)
    with pytest.raises(ValueError):
        DemoPerformer(lost_rate=0.9)

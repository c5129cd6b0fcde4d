"""The continuation benchmark counts every trial, scores lost joints as lost, and plays the product's path.

Found by an audit of the figures' honesty: a learner that failed on a clip left the medians (the
baselines kept their rows, so the methods were compared on different joints); a joint whose
prediction was lost left the rhythm-kept count, which then rose; and the figures were computed on
an open-ended rollout, not on what ``play --sustain`` commands through the engine and safety layer.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.optim import bench_continue
from core.optim.continuation import score_prediction, split_clip
from core.optim.synthetic import synthetic_motion
from core.playback.offline import commanded_path
from core.robot import load_profile
from core.trajectory import JointTrajectory
from core.upg.held import held_output

PROFILE = load_profile("bioloid")


def _wave_clip(seconds: float = 12.0, fps: float = 30.0) -> JointTrajectory:
    t = np.arange(int(seconds * fps)) / fps
    shoulder = 80.0 + 20.0 * np.sin(2 * np.pi * 1.0 * t)
    elbow = 40.0 + 15.0 * np.sin(2 * np.pi * 1.0 * t + 0.7)
    return JointTrajectory(t, np.column_stack([shoulder, elbow]), ("r_shoulder_pitch", "r_elbow"), source="wave")


def test_a_lost_prediction_is_the_worst_and_its_joint_still_counts_as_moving():
    split = split_clip(_wave_clip())
    lost = np.full((split.times.size, 2), np.nan)
    scores = score_prediction(split, lost)
    assert [s.moving for s in scores] == [True, True]          # the demonstration moves
    assert all(s.nrmse == np.inf and not s.rhythm_kept for s in scores)


def test_the_medians_keep_lost_values():
    rows = [dict(method="m", clip="c", moving=True, rhythm_kept=True, nrmse=1.0, aligned_nrmse=1.0,
                 rhythm_share=0.5, amplitude_ratio=1.0, offset_error=1.0, params=8, samples=10, train_time_s=0.1),
            dict(method="m", clip="c", moving=True, rhythm_kept=False, nrmse=np.inf, aligned_nrmse=np.inf,
                 rhythm_share=np.nan, amplitude_ratio=np.nan, offset_error=np.inf, params=8, samples=10,
                 train_time_s=0.1),
            dict(method="m", clip="c", moving=True, rhythm_kept=False, nrmse=np.inf, aligned_nrmse=np.inf,
                 rhythm_share=np.nan, amplitude_ratio=np.nan, offset_error=np.inf, params=8, samples=10,
                 train_time_s=0.1)]
    row = bench_continue.summarize_rows(rows, ["m"])[0]
    assert row["aligned_nrmse_median"] == np.inf and row["nrmse_median"] == np.inf
    assert row["rhythm_kept_pct"] == pytest.approx(100.0 / 3)
    assert row["rhythm_share_median"] == 0.5                    # NaN: does not apply, left out


def test_a_learner_that_fails_on_a_clip_keeps_its_rows_as_lost(monkeypatch):
    def broken(*a, **k):
        raise RuntimeError("learner broke")

    monkeypatch.setattr(bench_continue, "clip_and_seen_part",
                        lambda path, robot, f, w: (_wave_clip(), split_clip(_wave_clip(), f, w).training()))
    monkeypatch.setattr("core.optim.base.fit", broken)
    rows, failures = bench_continue.run_clip("wave.bvh", ["fast"], 0, "bioloid", 0.5, 0.8)
    mine = [r for r in rows if r["method"] == "fast"]
    baseline = [r for r in rows if r["method"] == "fourier"]
    assert len(mine) == len(baseline) > 0                       # the same joints as the baselines
    assert all(r["nrmse"] == np.inf and r["moving"] and not r["rhythm_kept"] for r in mine)
    assert failures and failures[0]["method"] == "fast"


def test_the_offline_path_is_the_players_with_the_loop_held_after_the_engines_blend():
    motion = synthetic_motion(freq_hz=1.0, duration=4.0)
    t = np.arange(0.0, 10.0, 0.01)
    engine = commanded_path(motion, PROFILE, t)
    player = held_output(motion, t, max_speed_dps=dict(zip(PROFILE.joint_names, PROFILE.max_speed_dps)))
    after_blend = t > 1.5                                       # the engine blends in from rest over 1 s
    assert np.abs(engine[after_blend] - player[after_blend]).max() < 1e-6
    assert np.abs(engine[t < 0.5] - player[t < 0.5]).max() > 1.0   # ... and it did blend: from rest


def test_a_stiffness_the_learner_picked_is_counted_as_a_fitted_number():
    from core.optim.base import fit
    from core.optim.synthetic import synthetic_trajectory

    picked = fit(synthetic_trajectory(), "fast")                   # default settings: b = 0, picked per joint
    n = bench_continue.count_parameters(picked, "r_elbow")
    picked.meta["settings"]["b"] = 20.0                             # as if the settings had given it
    assert bench_continue.count_parameters(picked, "r_elbow") == n - 1


def test_the_seen_part_does_not_depend_on_what_follows_it(tmp_path):
    # The pipeline ran on the whole clip before the cut: its smoothing and repair let the unseen part
    # shape the last seen frames (up to 1.3 degrees on the waves).
    import dataclasses

    from core.demo import DemoPerformer
    from core.io.skeleton_csv import write_skeleton_csv

    clip = DemoPerformer(seconds=8.0, seed=3).clip()
    changed = clip.positions.copy()
    half = clip.n_frames // 2
    changed[half:] = changed[half:][::-1]                       # what follows the cut, played backwards
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    write_skeleton_csv(clip, a)
    write_skeleton_csv(dataclasses.replace(clip, positions=changed), b)
    whole_a, seen_a = bench_continue.clip_and_seen_part(str(a), "bioloid", 0.5, 0.8)
    whole_b, seen_b = bench_continue.clip_and_seen_part(str(b), "bioloid", 0.5, 0.8)
    assert seen_a.n_frames == split_clip(whole_a, 0.5, 0.8).n_train
    assert np.allclose(seen_a.angles, seen_b.angles, equal_nan=True)
    assert not np.allclose(whole_a.angles[:seen_a.n_frames], whole_b.angles[:seen_a.n_frames], equal_nan=True)

"""Metric functions against hand-computed values, and scoring of an integrated rollout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.optim.metrics import (CONVERGED_NRMSE, bandpass, nrmse_percent, oscillator_part, playback_excess,
                                rhythm_share, score_motion, summarize)
from core.trajectory import JointTrajectory
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart


def test_nrmse_hand_values():
    target = np.array([0.0, 10.0, 20.0, 10.0])  # range 20
    pred = target + np.array([1.0, -1.0, 1.0, -1.0])  # RMSE 1
    assert nrmse_percent(pred, target) == pytest.approx(5.0)
    # invalid samples are ignored, for the range too: valid range 10, errors 3 and 0
    valid = np.array([True, True, False, False])
    assert nrmse_percent(np.array([3.0, 10.0, 99.0, 99.0]), target, valid) == pytest.approx(100 * math.sqrt(4.5) / 10)
    assert math.isnan(nrmse_percent(pred, target, np.zeros(4, bool)))
    assert nrmse_percent(np.ones(3), np.ones(3)) == 0.0
    assert nrmse_percent(np.zeros(3), np.ones(3)) == math.inf


def test_summarize_hand_values():
    row = summarize([1.0, 2.0, 6.0, 5.0], [0.5, 1.5, 4.0])
    assert row["n_trajectories"] == 4
    assert row["convergence_rate"] == pytest.approx(75.0)  # 5.0 counts as converged
    assert row["mean_nrmse"] == pytest.approx(3.5)
    assert row["median_nrmse"] == pytest.approx(3.5)
    assert row["train_time_median_s"] == pytest.approx(1.5)
    assert row["train_time_total_s"] == pytest.approx(6.0)
    assert CONVERGED_NRMSE == 5.0


def _constant_motion(value: float) -> LearnedMotion:
    joint = JointModel("j", DiscretePart(value, np.zeros(1), np.array([value])), RhythmicPart.empty())
    return LearnedMotion((joint,), omega=1.0, duration=2.0, dt=0.01)


def test_score_motion_uses_the_integrated_rollout_and_valid_samples_only():
    times = np.arange(31) / 15.0
    target = 10.0 + 20.0 * np.sin(2 * np.pi * 0.5 * times)
    valid = np.ones(31, bool)
    valid[5:8] = False
    traj = JointTrajectory(times=times, angles=np.column_stack([target, np.full(31, 3.0)]),
                           joints=("j", "still"), valid=np.column_stack([valid, valid]))
    scores = score_motion(_constant_motion(10.0), traj)
    assert [s.joint for s in scores] == ["j"]  # "still" moves less than 10 degrees: not scored
    t = target[valid]
    expected = 100 * np.sqrt(np.mean((t - 10.0) ** 2)) / (t.max() - t.min())
    assert scores[0].nrmse == pytest.approx(expected)
    assert not scores[0].converged


def test_playback_excess_sees_what_the_samples_miss():
    # a 6 Hz wiggle of 30 degrees sampled at 12 fps lands on its zeros: the samples show a still joint
    times = np.arange(25) / 12.0
    wiggle = JointModel("j", DiscretePart(50.0, np.zeros(1), np.array([50.0])),
                        RhythmicPart(np.array([1.0]), np.array([np.pi / 2]), np.zeros(1), np.array([[30.0]])))
    motion = LearnedMotion((wiggle,), omega=2 * np.pi * 6.0, duration=2.0, dt=0.001)
    demo = JointTrajectory(times=times, angles=(40.0 + 20.0 * (times > 1.0))[:, None], joints=("j",))
    (beyond, over), = playback_excess(motion, demo, {"j": 360.0}, dt=0.002).values()
    assert beyond > 50.0          # up to 30 degrees past a 20-degree range: well over half of it
    assert over > 30.0            # 6 Hz x 30 degrees peaks at 1131 deg/s
    calm = playback_excess(_constant_motion(50.0), demo, {"j": 360.0})
    assert calm["j"] == (0.0, 0.0)


def test_scored_joint_missing_from_motion_counts_as_failed():
    times = np.arange(10) / 15.0
    traj = JointTrajectory(times=times, angles=np.linspace(0, 30, 10)[:, None], joints=("other",))
    (score,) = score_motion(_constant_motion(0.0), traj)
    assert score.nrmse == math.inf and not score.converged


def test_rhythm_share_of_a_wave_over_a_slow_offset():
    times = np.arange(91) / 15.0  # 6 s at 15 fps
    offset = 30.0 * (1 - np.cos(np.pi * times / 6.0))  # 1/12 Hz: outside the band
    wave = 10.0 * np.sin(2 * np.pi * 1.2 * times)
    demo = offset + wave
    # the band-pass keeps the wave (away from the clip's ends) and drops the offset
    bp = bandpass(demo, times)
    assert np.max(np.abs(bp[15:-15] - wave[15:-15])) < 1.5
    assert bandpass(offset, times).std() < 0.1 * wave.std()
    # the oscillators carry the wave; the filter's attenuation near the ends keeps it below 1 (0.93 here)
    assert 0.9 < rhythm_share(demo, wave, times) < 1.0
    assert abs(rhythm_share(demo, np.zeros_like(wave), times)) < 1e-12  # none of it
    half = rhythm_share(demo, 0.5 * wave, times)
    assert 0.5 < half < rhythm_share(demo, wave, times)  # half the wave carried: less
    assert rhythm_share(demo, -wave, times) < -2.5  # wrong phase: worse than nothing
    valid = np.ones(91, bool)
    valid[40:44] = False
    lossy = demo.copy()
    lossy[40:44] = 500.0  # lost frames are interpolated over, not filtered
    assert rhythm_share(lossy, wave, times, valid) > 0.9
    assert math.isnan(rhythm_share(np.full(91, 3.0), wave, times))


def test_score_motion_reports_the_rhythm_share_of_the_oscillators():
    times = np.arange(46) / 15.0
    amp_times = np.array([0.0])
    joint = JointModel("j", DiscretePart(40.0, np.zeros(1), np.array([40.0])),
                       RhythmicPart(np.array([1.0]), np.array([0.3]), amp_times, np.array([[12.0]]), 10.0, 5.0))
    motion = LearnedMotion((joint,), omega=2 * np.pi * 1.1, duration=3.0, dt=0.01)
    osc = oscillator_part(motion, times)[:, 0]
    assert np.allclose(osc, 12.0 * np.cos(2 * np.pi * 1.1 * times + 0.3), atol=1e-9)
    demo = 40.0 + osc
    traj = JointTrajectory(times=times, angles=demo[:, None], joints=("j",))
    (score,) = score_motion(motion, traj, with_rhythm=True)
    assert score.nrmse == pytest.approx(0.0, abs=1e-6)
    assert score.rhythm_share > 0.8  # a 3 s clip: the band-pass's ends cap it (0.84 here)
    assert math.isnan(score_motion(motion, traj)[0].rhythm_share)  # only when asked for

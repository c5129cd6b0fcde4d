"""Metric functions against hand-computed values, and scoring of an integrated rollout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.optim.metrics import CONVERGED_NRMSE, nrmse_percent, score_motion, summarize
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


def test_scored_joint_missing_from_motion_counts_as_failed():
    times = np.arange(10) / 15.0
    traj = JointTrajectory(times=times, angles=np.linspace(0, 30, 10)[:, None], joints=("other",))
    (score,) = score_motion(_constant_motion(0.0), traj)
    assert score.nrmse == math.inf and not score.converged

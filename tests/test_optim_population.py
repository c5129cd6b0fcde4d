"""PSO, ICA, ABC and CMA-ES: as minimisers, and as UPG learners sharing one budget."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import CancelledError
from core.optim.abc import ABC
from core.optim.base import default_settings, fit
from core.optim.cmaes import CMAES
from core.optim.ica import ICA
from core.optim.metrics import score_motion
from core.optim.pso import PSO
from core.optim.synthetic import synthetic_motion, synthetic_trajectory
from core.trajectory import JointTrajectory

OPTIMIZERS = [PSO, ICA, ABC, CMAES]
LEARNERS = ["pso", "ica", "abc", "cmaes"]


def _minimise(cls, f, dim, budget, seed=0):
    opt = cls(dim, np.random.default_rng(seed), 30)
    used = 0
    while used < budget:
        x = opt.ask()
        assert x.min() >= 0.0 and x.max() <= 1.0
        opt.tell(x, f(x))
        used += len(x)
    return opt.best


def _sphere(x):
    return np.sum((x - 0.3) ** 2, axis=1)


@pytest.mark.parametrize("cls", OPTIMIZERS)
def test_minimises_a_shifted_sphere(cls):
    best_x, best_f = _minimise(cls, _sphere, 5, 3000)
    assert best_f < 1e-6
    assert np.allclose(best_x, 0.3, atol=2e-3)


@pytest.mark.parametrize("cls", OPTIMIZERS)
def test_minimiser_is_reproducible(cls):
    a = _minimise(cls, _sphere, 4, 600, seed=2)
    b = _minimise(cls, _sphere, 4, 600, seed=2)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]


def _one_joint_problem():
    """One joint of the compact synthetic motion: within the budget the black-box learners find it."""
    motion = synthetic_motion(1.0, 4.0, 15.0)
    motion = type(motion)(motion.joints[:1], motion.omega, motion.duration, motion.dt,
                          loop_start=motion.loop_start, loop_end=motion.loop_end)
    settings = {"max_oscillators": 1, "budget": 1500}
    return synthetic_trajectory(motion, fps=30.0), settings


@pytest.mark.parametrize("name", LEARNERS)
def test_learner_reproduces_a_small_synthetic_motion(name):
    traj, overrides = _one_joint_problem()
    settings = default_settings(name)
    for k, v in overrides.items():
        setattr(settings, k, v)
    seen = []
    motion = fit(traj, name, settings, progress=lambda info: seen.append(info.rollouts))
    assert seen[-1] == settings.budget  # the shared budget, exactly
    (score,) = score_motion(motion, traj)
    assert score.nrmse < 10.0, score.nrmse


@pytest.mark.parametrize("name", LEARNERS)
def test_cancel_seed_flat_and_lost_frames(name):
    traj, overrides = _one_joint_problem()
    settings = default_settings(name)
    for k, v in overrides.items():
        setattr(settings, k, v)
    settings.budget = 300
    calls = []
    with pytest.raises(CancelledError):
        fit(traj, name, settings, progress=lambda info: calls.append(info) or False)
    assert len(calls) == 1
    a, b = fit(traj, name, settings, seed=4), fit(traj, name, settings, seed=4)
    a.meta.pop("train_time_s"), b.meta.pop("train_time_s")
    assert a.to_json() == b.to_json()
    angles = traj.angles.copy()
    angles[3:7] = np.nan
    lossy = JointTrajectory(times=traj.times, angles=np.column_stack([angles, np.full(len(angles), 5.0)]),
                            joints=traj.joints + ("flat",))
    motion = fit(lossy, name, settings)
    assert "flat" in motion.joint_names
    assert all(np.isfinite(s.nrmse) for s in score_motion(motion, lossy))

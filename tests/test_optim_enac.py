"""NLUPGNN with episodic Natural Actor-Critic: gradient estimate, recovery, seeds, cancel, odd inputs."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import CancelledError
from core.optim.base import fit
from core.optim.compact_layout import CompactLayout
from core.optim.enac import ENACSettings, _unit_output, enac_gradient
from core.optim.metrics import rhythm_share, score_motion, oscillator_part
from core.optim.structure import Structure
from core.optim.synthetic import synthetic_motion, synthetic_trajectory
from core.trajectory import JointTrajectory

FAST_ENAC = {"iterations": 15, "max_oscillators": 2}  # keeps this file well under a minute


def _unit_return(layout, times, target, theta):
    out = _unit_output(layout, times, 1, np.atleast_2d(theta))
    return -100 * np.sqrt(np.mean((out - target[None, :]) ** 2, axis=1)) / np.ptp(target)


def test_natural_gradient_matches_finite_difference_direction():
    times = np.arange(46) / 15.0
    s = ENACSettings()
    layout = CompactLayout(Structure(2 * np.pi, 1, 0.5, None, np.zeros(1), 20.0), s.d, s.a, s.c, s.dt)
    truth = np.array([0.3, 12.0])
    target = _unit_output(layout, times, 1, truth[None])[0]
    theta0 = truth + np.array([0.2, -1.5])
    sigma = 1e-3
    eps = np.random.default_rng(0).normal(size=(400, theta0.size))
    returns = _unit_return(layout, times, target, theta0 + sigma * eps)
    w, baseline = enac_gradient(eps / sigma, returns)
    h = 1e-6
    fd = np.array([(_unit_return(layout, times, target, theta0 + h * e)[0]
                    - _unit_return(layout, times, target, theta0 - h * e)[0]) / (2 * h) for e in np.eye(theta0.size)])
    cosine = w @ fd / (np.linalg.norm(w) * np.linalg.norm(fd))
    assert cosine > 0.9
    # for Gaussian exploration the Fisher matrix is I / sigma^2: w = sigma^2 * gradient
    assert np.linalg.norm(w) == pytest.approx(sigma ** 2 * np.linalg.norm(fd), rel=0.2)
    assert baseline == pytest.approx(_unit_return(layout, times, target, theta0)[0], abs=0.05)


def test_reproduces_a_synthetic_motion_and_puts_the_wave_in_its_units():
    motion = synthetic_motion(1.0, 5.0, 15.0)
    traj = synthetic_trajectory(motion, fps=30.0)
    learned = fit(traj, "enac", ENACSettings(**FAST_ENAC))
    scores = score_motion(learned, traj)
    assert all(sc.nrmse < 3.0 for sc in scores), [sc.nrmse for sc in scores]
    assert all(j.rhythmic.n_oscillators >= 1 for j in learned.joints)
    assert learned.omega / (2 * np.pi) == pytest.approx(1.0, rel=0.03)
    osc = oscillator_part(learned, traj.times)
    shares = [rhythm_share(traj.angles[:, k], osc[:, learned.joint_names.index(n)], traj.times)
              for k, n in enumerate(traj.joints)]
    assert min(shares) > 0.8, shares
    assert isinstance(learned.meta["coupling"], list)


def test_seeded_runs_are_identical_and_seeds_differ():
    traj = synthetic_trajectory(synthetic_motion(1.0, 3.0))
    settings = ENACSettings(**FAST_ENAC)
    a = fit(traj, "enac", settings, seed=5)
    b = fit(traj, "enac", settings, seed=5)
    c = fit(traj, "enac", settings, seed=6)
    for m in (a, b, c):
        m.meta.pop("train_time_s")
    assert a.to_json() == b.to_json()
    assert a.to_json() != c.to_json()


def test_cancel_within_one_iteration():
    traj = synthetic_trajectory(synthetic_motion(1.0, 5.0), fps=30.0)
    seen = []

    def progress(info):
        seen.append(info.iteration)
        return len(seen) < 3

    with pytest.raises(CancelledError):
        fit(traj, "enac", ENACSettings(**FAST_ENAC), progress=progress)
    assert seen == [0, 1, 2]     # the offset's report, then one per eNAC iteration


def test_flat_and_lossy_trajectories():
    times = np.arange(40) / 15.0
    flat = JointTrajectory(times=times, angles=np.full((40, 1), 7.0), joints=("a",))
    assert score_motion(fit(flat, "enac", ENACSettings(**FAST_ENAC)), flat) == []
    traj = synthetic_trajectory(synthetic_motion(1.0, 3.0))
    angles = traj.angles.copy()
    angles[5:9] = np.nan
    lossy = JointTrajectory(times=traj.times, angles=angles, joints=traj.joints)
    scores = score_motion(fit(lossy, "enac", ENACSettings(**FAST_ENAC)), lossy)
    assert len(scores) == 2 and all(np.isfinite(sc.nrmse) and sc.nrmse < 5 for sc in scores)

"""Learning a long take holds the candidates' basis about once, not once per design or temporary."""

from __future__ import annotations

import tracemalloc

import numpy as np

import core.optim.structure as structure
from core.optim.goals import GoalSearch, JointData, _Design
from core.optim.structure import goal_step_basis


def test_the_basis_computed_in_blocks_is_the_basis():
    t = np.arange(0.0, 12.0, 1 / 30)
    starts = np.concatenate([[0.0], np.arange(0.5, 11.0, 0.2)])
    ramps = np.resize([0.0, 0.3, 1.0], starts.size)
    ramps[0] = 0.0
    whole = goal_step_basis(t, starts, 20.0, 10.0, 0.01, ramps)
    old, structure._BASIS_BLOCK = structure._BASIS_BLOCK, 7
    try:
        blocked = goal_step_basis(t, starts, 20.0, 10.0, 0.01, ramps)
    finally:
        structure._BASIS_BLOCK = old
    np.testing.assert_array_equal(blocked, whole)


def test_a_design_reads_the_basis_where_every_sample_is_valid():
    t = np.arange(0.0, 4.0, 1 / 30)
    basis = goal_step_basis(t, np.array([0.0, 1.0, 2.0]), 20.0, 10.0, 0.01)
    y = np.sin(t)
    full = GoalSearch.of([JointData(y, np.ones(t.size, bool), 2.0, True)], 4.0)
    assert np.shares_memory(_Design(full, basis[:, :1], basis).items[0][4], basis)
    lost = np.ones(t.size, bool)
    lost[10:20] = False
    part = GoalSearch.of([JointData(y, lost, 2.0, True)], 4.0)
    assert not np.shares_memory(_Design(part, basis[:, :1], basis).items[0][4], basis)


def test_learning_a_long_take_holds_the_basis_about_once():
    # a 30 s take at 30 fps: the basis (900 samples x 2100 candidates) is 15 MB; learning it took
    # 114 MB at its peak (eight closed-form temporaries of the basis's size, and a copy of it per
    # design), a 2-minute take 1.6 GB
    from core.capture.pipeline import clip_to_robot
    from core.demo import DemoPerformer
    from core.optim import fit
    from core.optim.candidates import Candidates
    from core.optim.compact import structure_settings
    from core.optim.fast import FastSettings
    from core.robot import load_profile

    robot = clip_to_robot(DemoPerformer(seed=0, seconds=30).clip(), load_profile("bioloid"))
    fit(robot, "fast", seed=0)   # compiled kernels and caches first, so that only the fit is traced
    basis_bytes = robot.n_frames * len(Candidates.of(robot.duration, structure_settings(FastSettings())).starts) * 8
    tracemalloc.start()
    try:
        fit(robot, "fast", seed=0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 3 * basis_bytes, (peak / 1e6, basis_bytes / 1e6)

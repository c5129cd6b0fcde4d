"""Batch rollouts against an independent ODE solution, single rollouts, dt and tempo."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from core.upg.rollout import rollout_joint_batch, rollout_motion


def reference_joint(y0, goal_times, goals, b, d, omega, ratio, phase, amp_times, amps, a, c, times):
    """The model's ODE (h, y, v, rho_i, r_i) solved by scipy, segment by segment between schedule knots."""
    n_osc = len(ratio)
    knots = np.union1d(goal_times, amp_times)
    t_end = max(times.max(), 1e-9)

    def rhs(t, s, g, amp):
        h, y, v = s[0], s[1], s[2]
        rho, r = s[3:3 + n_osc], s[3 + n_osc:]
        return np.concatenate([[d * (1 - h), h ** 4 * v, -(b * b / 4) * (y - g) - b * v], c * (amp - rho), a * (rho - r)])

    state = np.concatenate([[0.0, y0, 0.0], amps[:, 0], amps[:, 0]])
    out = np.empty(times.size)
    seg_edges = np.append(knots[knots < t_end], t_end)
    for k in range(seg_edges.size - 1):
        t0, t1 = seg_edges[k], seg_edges[k + 1]
        g = goals[np.searchsorted(goal_times, t0, side="right") - 1]
        amp = amps[:, np.searchsorted(amp_times, t0, side="right") - 1]
        inside = (times >= t0) & ((times < t1) | (k == seg_edges.size - 2))
        sol = solve_ivp(rhs, (t0, t1), state, args=(g, amp), rtol=1e-10, atol=1e-10, dense_output=True)
        if inside.any():
            s = sol.sol(times[inside])
            angle = np.outer(ratio * omega, times[inside]) + phase[:, None]
            out[inside] = s[1] + (s[3 + n_osc:] * np.cos(angle)).sum(axis=0)
        state = sol.y[:, -1]
    return out


def random_candidates(rng, n_pop, n_osc, n_goals, n_amps):
    return dict(
        y0=rng.uniform(-30, 30, n_pop), goal_times=np.r_[0.0, np.sort(rng.uniform(0.1, 2.5, n_goals - 1))],
        goals=rng.uniform(-60, 60, (n_pop, n_goals)), b=rng.uniform(5, 50, n_pop), d=rng.uniform(0.5, 20, n_pop),
        omega=rng.uniform(3, 9, n_pop), freq_ratio=rng.uniform(0.5, 4, (n_pop, n_osc)),
        phase=rng.uniform(-np.pi, np.pi, (n_pop, n_osc)),
        amp_times=np.r_[0.0, np.sort(rng.uniform(0.1, 2.5, n_amps - 1))],
        amplitudes=rng.uniform(0, 30, (n_pop, n_osc, n_amps)), a=rng.uniform(5, 20, n_pop), c=rng.uniform(1, 10, n_pop),
    )


def single(params, p):
    """Candidate ``p`` of a batch as a batch of one."""
    out = {}
    for key, val in params.items():
        out[key] = val if key in ("goal_times", "amp_times") else np.asarray(val)[p:p + 1]
    return out


def test_batch_matches_independent_ode_solution():
    rng = np.random.default_rng(1)
    params = random_candidates(rng, 4, 3, 3, 3)
    times = np.arange(0, 3.0, 1 / 15)
    out = rollout_joint_batch(**params, times=times, dt=0.002)
    for p in range(4):
        ref = reference_joint(*(np.asarray(params[k])[p] if k not in ("goal_times", "amp_times") else params[k]
                                for k in ("y0", "goal_times", "goals", "b", "d", "omega", "freq_ratio", "phase",
                                          "amp_times", "amplitudes", "a", "c")), times)
        # the only approximation is h^4 frozen at its step mean during the soft start
        np.testing.assert_allclose(out[p], ref, atol=2e-3)


def test_batch_equals_single_rollouts():
    rng = np.random.default_rng(2)
    params = random_candidates(rng, 6, 4, 4, 3)
    times = rng.uniform(0, 3, 50)  # unsorted, off-grid sample times
    batch = rollout_joint_batch(**params, times=times, dt=0.005)
    for p in range(6):
        np.testing.assert_allclose(batch[p], rollout_joint_batch(**single(params, p), times=times, dt=0.005)[0],
                                   rtol=0, atol=1e-9)


def test_shared_scalar_gains_equal_per_candidate_arrays():
    rng = np.random.default_rng(3)
    params = random_candidates(rng, 5, 2, 3, 3)
    times = np.linspace(0, 2.5, 40)
    scalar = dict(params, b=20.0, d=10.0, a=12.0, c=4.0)
    arrays = dict(params, b=np.full(5, 20.0), d=np.full(5, 10.0), a=np.full(5, 12.0), c=np.full(5, 4.0))
    # a hair of difference forces the per-candidate code path; the result must not move
    arrays["a"] = np.full(5, 12.0) + np.r_[0.0, np.full(4, 1e-13)]
    arrays["d"] = np.full(5, 10.0) + np.r_[0.0, np.full(4, 1e-13)]
    np.testing.assert_allclose(rollout_joint_batch(**scalar, times=times, dt=0.005),
                               rollout_joint_batch(**arrays, times=times, dt=0.005), atol=1e-9)


def test_one_and_ten_millisecond_steps_agree():
    rng = np.random.default_rng(4)
    params = random_candidates(rng, 16, 4, 4, 4)
    times = np.arange(0, 3.0, 1 / 15)
    fine = rollout_joint_batch(**params, times=times, dt=0.001)
    coarse = rollout_joint_batch(**params, times=times, dt=0.010)
    # goals span up to 120 deg; the soft-start quadrature error stays below 1e-4 of that
    assert np.abs(fine - coarse).max() < 0.012


def test_large_gain_reproduces_the_learners_closed_form():
    """output ~ y + sum rho_i cos(ratio_i omega t + phase_i), rho the c-smoothed schedule."""
    rng = np.random.default_rng(5)
    params = random_candidates(rng, 8, 3, 2, 3)
    a, c = 400.0, 5.0
    params.update(a=a, c=c)
    times = np.arange(0, 3.0, 1 / 15)
    out = rollout_joint_batch(**params, times=times, dt=0.005)
    no_rhythm = rollout_joint_batch(**dict(params, amplitudes=np.zeros_like(params["amplitudes"])), times=times, dt=0.005)
    amps, knots = params["amplitudes"], params["amp_times"]
    rho = np.repeat(amps[:, :, :1], times.size, axis=2)
    for k in range(1, knots.size):
        lag = np.maximum(times - knots[k], 0.0)
        rho = rho + (amps[:, :, k] - amps[:, :, k - 1])[:, :, None] * (1 - np.exp(-c * lag))[None, None, :]
    angle = (params["freq_ratio"] * params["omega"][:, None])[:, :, None] * times + params["phase"][:, :, None]
    closed = no_rhythm + (rho * np.cos(angle)).sum(axis=1)
    # |r - rho| <= c |dA| / a per oscillator (rho' is at most c |dA|, r lags it at rate a)
    bound = (c / a) * np.abs(np.diff(amps, axis=2)).max(axis=2).sum(axis=1)
    assert np.all(np.abs(out - closed).max(axis=1) <= bound + 1e-9)
    # with a constant amplitude the rollout is the closed form exactly
    flat = dict(params, amp_times=np.zeros(1), amplitudes=amps[:, :, :1])
    exact = no_rhythm + (amps[:, :, :1] * np.cos(angle)).sum(axis=1)
    np.testing.assert_allclose(rollout_joint_batch(**flat, times=times, dt=0.005), exact, atol=1e-9)


def test_tempo_scales_time():
    rng = np.random.default_rng(6)
    params = random_candidates(rng, 3, 2, 3, 2)
    times = np.linspace(0, 1.5, 31)
    fast = rollout_joint_batch(**params, times=times, dt=0.004, tempo=2.0)
    np.testing.assert_allclose(fast, rollout_joint_batch(**params, times=2 * times, dt=0.008), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(y0=st.floats(-90, 90), goal=st.floats(-90, 90), b=st.floats(1, 60), d=st.floats(0.2, 30),
       dt=st.sampled_from([0.001, 0.004, 0.010]))
def test_discrete_part_reaches_goal_without_overshoot(y0, goal, b, d, dt):
    times = np.arange(0, 8.0 / min(b, d) + 40.0 / b, dt)
    y = rollout_joint_batch(y0, [0.0], [[goal]], b, d, 1.0, np.zeros((1, 0)), np.zeros((1, 0)), [0.0],
                            np.zeros((1, 0, 1)), 10.0, 5.0, times, dt)[0]
    err = (y - goal) * np.sign(y0 - goal)
    assert np.all(err >= -1e-9 * max(1.0, abs(y0 - goal)))  # never crosses the goal
    assert np.all(np.diff(err) <= 1e-9 * max(1.0, abs(y0 - goal)))  # approaches monotonically
    assert abs(y[-1] - goal) <= 1e-3 * abs(y0 - goal) + 1e-9


def test_rollout_motion_columns_are_joint_rollouts():
    rng = np.random.default_rng(7)
    joints = []
    for j, n_osc in enumerate((0, 2, 3)):
        disc = DiscretePart(rng.uniform(-20, 20), [0.0, 1.0], rng.uniform(-40, 40, 2), b=15.0, d=8.0)
        rhy = RhythmicPart(np.arange(1, n_osc + 1, dtype=float), rng.uniform(-3, 3, n_osc), [0.0, 0.7],
                           rng.uniform(0, 20, (n_osc, 2)), a=10.0, c=4.0)
        joints.append(JointModel(f"j{j}", disc, rhy))
    motion = LearnedMotion(tuple(joints), omega=2 * np.pi, duration=2.0, dt=0.005)
    times = np.arange(0, 2.0, 1 / 15)
    out = rollout_motion(motion, times)
    assert out.shape == (times.size, 3)
    for j, joint in enumerate(motion.joints):
        dp, rp = joint.discrete, joint.rhythmic
        col = rollout_joint_batch(dp.y0, dp.goal_times, dp.goals[None], dp.b, dp.d, motion.omega, rp.freq_ratio[None],
                                  rp.phase[None], rp.amp_times, rp.amplitudes[None], rp.a, rp.c, times, 0.005)[0]
        np.testing.assert_array_equal(out[:, j], col)


@pytest.mark.parametrize("change, message", [
    (dict(goals=np.zeros(3)), "goals"),
    (dict(goal_times=[0.0, 0.5]), "goal_times"),
    (dict(amplitudes=np.zeros((2, 1, 3))), "amplitudes"),
    (dict(b=np.ones(3)), "'b'"),
    (dict(times=[-1.0, 0.0]), "times"),
    (dict(amp_times=[0.5]), "amp_times"),
])
def test_bad_arguments_name_the_field(change, message):
    params = dict(y0=0.0, goal_times=[0.0], goals=np.zeros((2, 1)), b=20.0, d=10.0, omega=6.0,
                  freq_ratio=np.ones((2, 1)), phase=np.zeros((2, 1)), amp_times=[0.0], amplitudes=np.ones((2, 1, 1)),
                  a=10.0, c=5.0, times=[0.0, 0.1], dt=0.01)
    params.update(change)
    with pytest.raises(ValueError, match=message):
        rollout_joint_batch(**params)


@pytest.mark.parametrize("uniform_times", [True, False])
@pytest.mark.parametrize("shared_gains", [True, False])
def test_compiled_and_numpy_paths_agree(uniform_times, shared_gains):
    """The numba loops (when installed) and the numpy code compute the same rollout."""
    rng = np.random.default_rng(8)
    params = random_candidates(rng, 7, 4, 3, 4)
    if shared_gains:
        params.update(b=20.0, d=10.0, a=12.0, c=5.0)
    times = np.arange(0, 600) * 0.005 if uniform_times else np.sort(rng.uniform(0, 3, 300))
    fast = rollout_joint_batch(**params, times=times, dt=0.005, use_numba=True)
    slow = rollout_joint_batch(**params, times=times, dt=0.005, use_numba=False)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)

"""Vectorised batch rollouts of UPG networks (many candidate parameter sets at once).

A rollout starts in the state the model prescribes: discrete output ``y0`` at
rest with the soft-start signal ``h = 0``; every oscillator *on its limit cycle*,
radius ``amplitudes[:, 0]`` and locked at the clock's phase. From there

* the **discrete part** is stepped with the exact per-step maps of
  :mod:`core.upg.discrete` on a grid made of the ``dt`` grid plus every sample
  time and every goal time (steps land on them; the goal is piecewise constant
  per step, so goal switches are exact);
* the **rhythmic part** needs no stepping: started locked and never perturbed,
  the phase error of :mod:`core.upg.hopf` stays identically 0, so each phase is
  the clock's ``freq_ratio * omega * t + phase``; and ``rho``, ``r`` are linear
  filters of the piecewise-constant amplitude schedule, evaluated in closed form
  (the exact solution, identical for every ``dt``).

So ``output(t) = y(t) + sum_i r_i(t) cos(freq_ratio_i omega t + phase_i)`` where
``r_i`` is the schedule passed through the lags ``c`` then ``a``: for large ``a`` and
``c`` it approaches the learners' closed form ``y + sum rho_i cos(...)``.
Tempo ``k`` runs the whole system in motion time ``k t`` (clock, schedules and all
rates), so the output at tempo ``k`` equals the tempo-1 output at ``k t``.
"""

from __future__ import annotations

import numpy as np

from core.upg import kernels
from core.upg.discrete import mean_h4, transition
from core.upg.hopf import radius_step_response
from core.upg.model import LearnedMotion

# grid points closer than this (s of motion time) are one point
_MERGE_TOL = 1e-9


def _per_candidate(value, n_pop: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return np.full(n_pop, float(arr))
    if arr.shape != (n_pop,):
        raise ValueError(f"{name!r} must be a scalar or have shape ({n_pop},), got {arr.shape}")
    return arr


def _schedule_times(value, name: str) -> np.ndarray:
    t = np.asarray(value, dtype=np.float64)
    if t.ndim != 1 or t.size == 0 or t[0] != 0.0 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
        raise ValueError(f"{name!r} must be a 1-D strictly increasing array starting at 0")
    return t


def _shared_or_row(values: np.ndarray) -> np.ndarray:
    """``values`` (P,) as a (1, P) row, or as (1, 1) when all candidates share one value."""
    return values[None, :1] if np.all(values == values[0]) else values[None, :]


def step_grid(t_end: float, step: float, extra: np.ndarray) -> np.ndarray:
    """Integration grid on ``[0, t_end]``: multiples of ``step`` plus the ``extra`` points.

    Parameters
    ----------
    t_end : float
        Last time (s), >= 0.
    step : float
        Nominal step (s), > 0.
    extra : ndarray, shape (n,)
        Points the steps must land on (sample and schedule times); those outside
        ``[0, t_end]`` are ignored.

    Returns
    -------
    ndarray, shape (n_grid,)
        Sorted, starting at 0, points closer than 1e-9 s merged.
    """
    n_uniform = int(np.floor(t_end / step + 1e-9))
    pts = np.concatenate([np.arange(n_uniform + 1) * step, extra[(extra >= 0) & (extra <= t_end)], [t_end]])
    pts.sort()
    keep = np.concatenate([[True], np.diff(pts) > _MERGE_TOL])
    return pts[keep]


def _transition_table(d, b, grid, steps):
    """Exact step maps for every step, shape (n_steps, P) each, or (n_steps, 1) when b and d are shared."""
    # soft start: u = 1 - h = exp(-d t) at each grid point, mean h^4 over each step
    d_col = _shared_or_row(d)
    b_col = _shared_or_row(b)
    if d_col.shape[1] != b_col.shape[1]:  # one shared, the other not: per candidate
        d_col, b_col = d[None, :], b[None, :]
    u_start = np.exp(-grid[:-1, None] * d_col)
    s = mean_h4(u_start, d_col, steps[:, None])
    return tuple(np.ascontiguousarray(f) for f in transition(s, b_col, steps[:, None]))


def _discrete_numpy(y0, goal_index, goal_per_step, f11, f12, f21, f22) -> np.ndarray:
    """The numpy path of the recurrence: vectorised over candidates, a loop over steps."""
    n_steps, n_pop = goal_per_step.shape
    # iterate on the error e = y - g (fewer array operations per step); it absorbs
    # each goal switch, and y = e + g is rebuilt afterwards in one vectorised pass
    switches = set(np.flatnonzero(np.diff(goal_index)) + 1)
    errors = np.empty((n_steps + 1, n_pop))
    errors[0] = y0 - goal_per_step[0]
    e = errors[0].copy()
    v = np.zeros(n_pop)
    for n in range(n_steps):
        if n in switches:
            e += goal_per_step[n - 1] - goal_per_step[n]
        e, v = f11[n] * e + f12[n] * v, f21[n] * e + f22[n] * v
        errors[n + 1] = e
    ys = errors
    ys[0] += goal_per_step[0]
    ys[1:] += goal_per_step
    return ys


def discrete_batch(y0: np.ndarray, goal_times: np.ndarray, goals: np.ndarray, b: np.ndarray, d: np.ndarray,
                   sample_times: np.ndarray, step: float, use_numba: bool = True) -> np.ndarray:
    """Discrete-part outputs of P candidates at the sample times (motion time).

    Parameters
    ----------
    y0, b, d : ndarray, shape (P,)
    goal_times : ndarray, shape (K,)
    goals : ndarray, shape (P, K)
    sample_times : ndarray, shape (n_times,)
        Motion times (s), >= 0, any order.
    step : float
        Nominal integration step (s of motion time).
    use_numba : bool
        Use the compiled loop of :mod:`core.upg.kernels` when numba is installed.

    Returns
    -------
    ndarray, shape (P, n_times)
    """
    n_pop = goals.shape[0]
    t_end = float(sample_times.max()) if sample_times.size else 0.0
    grid = step_grid(t_end, step, np.concatenate([sample_times, goal_times]))
    steps = np.diff(grid)
    # the goal in force over each step (a goal time within the merge tolerance counts as reached)
    goal_index = np.searchsorted(goal_times, grid[:-1] + _MERGE_TOL, side="right") - 1
    goal_per_step = np.ascontiguousarray(goals[:, goal_index].T)  # (n_steps, P)
    table = _transition_table(d, b, grid, steps)
    if kernels.HAVE_NUMBA and use_numba:
        ys = np.empty((grid.size, n_pop))
        kernels.discrete_recurrence_fast(y0, goal_per_step, *table, ys)
    else:
        ys = _discrete_numpy(y0, goal_index, goal_per_step, *table)
    # every sample time is (within the merge tolerance) a grid point
    idx = np.clip(np.searchsorted(grid, sample_times - _MERGE_TOL, side="left"), 0, grid.size - 1)
    return ys[idx].T


def rhythmic_batch(omega: np.ndarray, freq_ratio: np.ndarray, phase: np.ndarray, amp_times: np.ndarray,
                   amplitudes: np.ndarray, a: np.ndarray, c: np.ndarray, sample_times: np.ndarray,
                   use_numba: bool = True) -> np.ndarray:
    """Sum of the oscillators' offsets ``sum_i r_i cos(theta_i)`` at the sample times (exact).

    Parameters
    ----------
    omega, a, c : ndarray, shape (P,)
    freq_ratio, phase : ndarray, shape (P, M)
    amp_times : ndarray, shape (Ka,)
    amplitudes : ndarray, shape (P, M, Ka)
    sample_times : ndarray, shape (n_times,)
        Motion times (s).
    use_numba : bool
        Use the compiled sum of :mod:`core.upg.kernels` when numba is installed.

    Returns
    -------
    ndarray, shape (P, n_times)
    """
    n_pop, n_osc = freq_ratio.shape
    if n_osc == 0:
        return np.zeros((n_pop, sample_times.size))
    # r(t) = A_0 + sum_{k>=1} (A_k - A_{k-1}) R(t - t_k), R the cascade's step response
    jumps = np.ascontiguousarray(np.diff(amplitudes, axis=2))  # (P, M, Ka-1)
    lags = sample_times[None, :] - amp_times[1:, None]  # (Ka-1, n)
    if np.all(a == a[0]) and np.all(c == c[0]):  # shared gains: one response for all candidates
        response = radius_step_response(a[0], c[0], lags)[None]  # (1, Ka-1, n)
    else:
        response = radius_step_response(a[:, None, None], c[:, None, None], lags[None])  # (P, Ka-1, n)
    angular = freq_ratio * omega[:, None]
    if kernels.HAVE_NUMBA and use_numba:
        out = np.empty((n_pop, sample_times.size))
        gaps = np.diff(sample_times)
        uniform = bool(gaps.size and np.all(np.abs(gaps - gaps[0]) <= 1e-12 * max(1.0, abs(gaps[0]))))
        kernels.rhythm_sum_fast(np.ascontiguousarray(amplitudes[:, :, 0]), jumps, np.ascontiguousarray(response),
                                angular, np.ascontiguousarray(phase), sample_times, uniform, out)
        return out
    radius = np.repeat(amplitudes[:, :, :1], sample_times.size, axis=2)  # (P, M, n)
    if jumps.shape[2]:
        per_candidate = response.shape[0] == n_pop
        radius = radius + np.einsum("pmk,pkn->pmn" if per_candidate else "pmk,kn->pmn", jumps,
                                    response if per_candidate else response[0])
    angle = angular[:, :, None] * sample_times[None, None, :] + phase[:, :, None]
    return np.einsum("pmn,pmn->pn", radius, np.cos(angle))


def rollout_joint_batch(y0, goal_times, goals, b, d, omega, freq_ratio, phase, amp_times, amplitudes,
                        a, c, times, dt: float, tempo: float = 1.0, use_numba: bool = True) -> np.ndarray:
    """Outputs (degrees) of P candidate single-joint UPG networks at the sample times.

    Parameters
    ----------
    y0, b, d : float or ndarray, shape (P,)
        Initial output (deg), discrete stiffness and soft-start rate (1/s).
    goal_times : ndarray, shape (K,)
        Shared goal schedule times (s of motion time), starting at 0.
    goals : ndarray, shape (P, K)
        Goals (deg) per candidate.
    omega : ndarray, shape (P,)
        Clock angular frequency (rad/s).
    freq_ratio, phase : ndarray, shape (P, M)
        Oscillator frequency ratios (> 0) and phase offsets (rad); M may be 0.
    amp_times : ndarray, shape (Ka,)
        Shared amplitude schedule times (s), starting at 0.
    amplitudes : ndarray, shape (P, M, Ka)
        Amplitude targets (deg, >= 0).
    a, c : float or ndarray, shape (P,)
        Radial gain and amplitude-smoothing rate (1/s).
    times : ndarray, shape (n_times,)
        Sample times (s of wall time from 0, >= 0), e.g. the clip's timestamps.
    dt : float
        Integration step (s of wall time); 1 ms and 10 ms agree closely.
    tempo : float
        Playback speed (> 0): the result equals the tempo-1 rollout at ``tempo * times``.
    use_numba : bool
        Use the compiled discrete-part loop when numba is installed (same arithmetic).

    Returns
    -------
    ndarray, shape (P, n_times)
    """
    goals = np.asarray(goals, dtype=np.float64)
    if goals.ndim != 2:
        raise ValueError(f"'goals' must have shape (P, K), got {goals.shape}")
    n_pop = goals.shape[0]
    goal_times = _schedule_times(goal_times, "goal_times")
    if goals.shape[1] != goal_times.size:
        raise ValueError(f"'goals' has {goals.shape[1]} columns but 'goal_times' has {goal_times.size} entries")
    amp_times = _schedule_times(amp_times, "amp_times")
    freq_ratio = np.asarray(freq_ratio, dtype=np.float64)
    phase = np.asarray(phase, dtype=np.float64)
    amplitudes = np.asarray(amplitudes, dtype=np.float64)
    if freq_ratio.ndim != 2 or freq_ratio.shape[0] != n_pop or phase.shape != freq_ratio.shape:
        raise ValueError(f"'freq_ratio' and 'phase' must have shape (P={n_pop}, M), got {freq_ratio.shape}, {phase.shape}")
    if amplitudes.shape != freq_ratio.shape + (amp_times.size,):
        raise ValueError(f"'amplitudes' must have shape {freq_ratio.shape + (amp_times.size,)}, got {amplitudes.shape}")
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or not np.all(np.isfinite(times)) or np.any(times < 0):
        raise ValueError("'times' must be a 1-D array of finite times >= 0")
    if not (dt > 0 and tempo > 0):
        raise ValueError(f"'dt' and 'tempo' must be positive, got dt={dt!r}, tempo={tempo!r}")
    y0, b, d, omega, a, c = (_per_candidate(v, n_pop, n) for v, n in
                             ((y0, "y0"), (b, "b"), (d, "d"), (omega, "omega"), (a, "a"), (c, "c")))
    motion_times = tempo * times
    offset = discrete_batch(y0, goal_times, goals, b, d, motion_times, tempo * dt, use_numba)
    return offset + rhythmic_batch(omega, freq_ratio, phase, amp_times, amplitudes, a, c, motion_times, use_numba)


def rollout_motion(motion: LearnedMotion, times, dt: float | None = None, tempo: float = 1.0) -> np.ndarray:
    """Joint outputs (degrees) of a learned motion at the sample times (no looping).

    Parameters
    ----------
    motion : LearnedMotion
    times : ndarray, shape (n_times,)
        Sample times (s from 0, >= 0).
    dt : float, optional
        Integration step (s); default ``motion.dt``.
    tempo : float
        Playback speed.

    Returns
    -------
    ndarray, shape (n_times, n_joints)
        Columns in ``motion.joint_names`` order.
    """
    step = motion.dt if dt is None else dt
    times = np.asarray(times, dtype=np.float64)
    out = np.empty((times.size, len(motion.joints)))
    for j, joint in enumerate(motion.joints):
        disc, rhy = joint.discrete, joint.rhythmic
        out[:, j] = rollout_joint_batch(
            disc.y0, disc.goal_times, disc.goals[None, :], disc.b, disc.d, motion.omega,
            rhy.freq_ratio[None, :], rhy.phase[None, :], rhy.amp_times, rhy.amplitudes[None, :, :],
            rhy.a, rhy.c, times, step, tempo,
        )[0]
    return out

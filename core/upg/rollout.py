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


def _transition_table(d, b, grid, steps, with_s: bool = False):
    """Exact step maps for every step, shape (n_steps, P) each, or (n_steps, 1) when b and d are shared.

    With ``with_s`` also the frozen ``s = mean h^4`` per step and the stiffness row, for ramped goals.
    """
    # soft start: u = 1 - h = exp(-d t) at each grid point, mean h^4 over each step
    d_col = _shared_or_row(d)
    b_col = _shared_or_row(b)
    if d_col.shape[1] != b_col.shape[1]:  # one shared, the other not: per candidate
        d_col, b_col = d[None, :], b[None, :]
    u_start = np.exp(-grid[:-1, None] * d_col)
    s = mean_h4(u_start, d_col, steps[:, None])
    table = tuple(np.ascontiguousarray(f) for f in transition(s, b_col, steps[:, None]))
    if with_s:
        return table, np.ascontiguousarray(s), np.ascontiguousarray(np.broadcast_to(b_col[0], (b_col.shape[1],)))
    return table


def ramp_fixed_point(rate: np.ndarray, s: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The lag of the discrete part behind a goal moving at ``rate``: ``(e*, v*, exact)``.

    With ``e = y - g`` and the goal moving at ``rate`` over a step of frozen
    ``s = mean h^4``, ``e' = s v - rate`` and ``v' = -(b^2/4) e - b v``: the
    fixed point is ``v* = rate / s``, ``e* = -4 v* / b``, and
    ``(e - e*, v - v*)`` follows the homogeneous map exactly. Where ``s`` is
    tiny (the first milliseconds of the soft start, ``exact`` False) the output
    barely moves: the caller lets the goal run ahead without a fixed point.
    """
    exact = s >= 1e-4
    inv_s = np.where(exact, 1.0 / np.where(exact, s, 1.0), 0.0)
    v_star = rate * inv_s
    return -4.0 * v_star / b, v_star, exact


def _discrete_ramped_numpy(y0, goal_start, rate, steps, s, b, f11, f12, f21, f22) -> np.ndarray:
    """Discrete recurrence with a linearly moving goal per step (numpy; see :func:`ramp_fixed_point`)."""
    n_steps, n_pop = goal_start.shape
    ys = np.empty((n_steps + 1, n_pop))
    y = np.array(y0, dtype=np.float64)
    v = np.zeros(n_pop)
    ys[0] = y
    for n in range(n_steps):
        e = y - goal_start[n]
        e_star, v_star, exact = ramp_fixed_point(rate[n], s[n], b)
        de, dv = e - e_star, v - v_star
        e_new = np.where(exact, e_star + f11[n] * de + f12[n] * dv, f11[n] * e + f12[n] * v - rate[n] * steps[n])
        v = np.where(exact, v_star + f21[n] * de + f22[n] * dv, f21[n] * e + f22[n] * v)
        y = goal_start[n] + rate[n] * steps[n] + e_new
        ys[n + 1] = y
    return ys


def goal_path_per_step(goal_times: np.ndarray, goals: np.ndarray, ramps: np.ndarray | None,
                       starts: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Goal at each step start and its rate over the step, shapes (n_steps, P) (rate None without ramps).

    Parameters
    ----------
    goal_times : ndarray, shape (K,)
    goals : ndarray, shape (P, K)
    ramps : ndarray, shape (K,) or None
    starts : ndarray, shape (n_steps,)
        Step start times; every ramp end is a step boundary.
    """
    idx = np.searchsorted(goal_times, starts + _MERGE_TOL, side="right") - 1
    current = goals[:, idx]
    if ramps is None or not np.any(ramps > 0):
        return np.ascontiguousarray(current.T), None
    length = ramps[idx]
    in_ramp = (length > 0) & (starts < goal_times[idx] + length - _MERGE_TOL)
    prev = goals[:, np.maximum(idx - 1, 0)]
    safe = np.where(in_ramp, length, 1.0)
    slope = (current - prev) / safe
    start_value = np.where(in_ramp, prev + slope * (starts - goal_times[idx]), current)
    return np.ascontiguousarray(start_value.T), np.ascontiguousarray(np.where(in_ramp, slope, 0.0).T)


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
                   sample_times: np.ndarray, step: float, use_numba: bool = True,
                   ramps: np.ndarray | None = None) -> np.ndarray:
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
    ramps : ndarray, shape (K,), optional
        Ramp of each goal change (s, shared by the candidates; :class:`~core.upg.model.DiscretePart`).
        Steps end on every ramp end; over a step the goal moves linearly and
        the step is exact (:func:`ramp_fixed_point`).

    Returns
    -------
    ndarray, shape (P, n_times)
    """
    n_pop = goals.shape[0]
    t_end = float(sample_times.max()) if sample_times.size else 0.0
    ramped = ramps is not None and bool(np.any(ramps > 0))
    knots = np.concatenate([sample_times, goal_times] + ([goal_times + ramps] if ramped else []))
    grid = step_grid(t_end, step, knots)
    steps = np.diff(grid)
    # the goal in force over each step (a goal time within the merge tolerance counts as reached)
    goal_index = np.searchsorted(goal_times, grid[:-1] + _MERGE_TOL, side="right") - 1
    if ramped:
        goal_start, rate = goal_path_per_step(goal_times, goals, ramps, grid[:-1])
        table, s, b_row = _transition_table(d, b, grid, steps, with_s=True)
        ss = np.ascontiguousarray(np.broadcast_to(s, (steps.size, n_pop)))
        bb = np.ascontiguousarray(np.broadcast_to(b_row, (n_pop,)))
        full = tuple(np.ascontiguousarray(np.broadcast_to(f, (steps.size, n_pop))) for f in table)
        if kernels.HAVE_NUMBA and use_numba:
            ys = np.empty((grid.size, n_pop))
            kernels.discrete_ramped_fast(np.asarray(y0, np.float64), goal_start, rate, steps, ss, bb, *full, ys)
        else:
            ys = _discrete_ramped_numpy(y0, goal_start, rate, steps, ss, bb, *full)
    else:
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
                        a, c, times, dt: float, tempo: float = 1.0, use_numba: bool = True,
                        ramps=None) -> np.ndarray:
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
    ramps : ndarray, shape (K,), optional
        Ramp (s) of each goal change, shared by the candidates (default: steps).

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
    ramps = None if ramps is None else np.asarray(ramps, dtype=np.float64)
    if ramps is not None and ramps.shape != goal_times.shape:
        raise ValueError(f"'ramps' must have one entry per goal time ({goal_times.size}), got {ramps.shape}")
    offset = discrete_batch(y0, goal_times, goals, b, d, motion_times, tempo * dt, use_numba, ramps)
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
            rhy.a, rhy.c, times, step, tempo, ramps=disc.ramps if disc.has_ramps else None,
        )[0]
    return out

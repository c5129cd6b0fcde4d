"""Optional numba-compiled inner loops (same arithmetic as the numpy paths they replace).

``HAVE_NUMBA`` says whether they are compiled; without numba the numpy code in
:mod:`core.upg.rollout` is used and these functions stay plain Python (the tests
compare both paths).
"""

from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit as _njit

    def _compile(func):
        return _njit(cache=True)(func)

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised where numba is absent
    def _compile(func):
        return func

    HAVE_NUMBA = False


def discrete_recurrence(y0, goal_per_step, f11, f12, f21, f22, ys):  # pragma: no cover - compiled
    """``e = y - g``, ``(e, v) <- F_n (e, v)`` for P candidates over n steps, outputs into ``ys`` (n+1, P).

    ``f..`` have shape (n_steps, P) or (n_steps, 1) (shared by all candidates):
    the exact per-step maps of :func:`core.upg.discrete.transition`.
    """
    n_steps, n_pop = goal_per_step.shape
    shared = f11.shape[1] == 1
    for p in range(n_pop):
        q = 0 if shared else p
        y = y0[p]
        v = 0.0
        ys[0, p] = y
        for n in range(n_steps):
            g = goal_per_step[n, p]
            e = y - g
            y = g + f11[n, q] * e + f12[n, q] * v
            v = f21[n, q] * e + f22[n, q] * v
            ys[n + 1, p] = y


discrete_recurrence_fast = _compile(discrete_recurrence)


def discrete_ramped(y0, goal_start, rate, steps, s, b, f11, f12, f21, f22, ys):  # pragma: no cover - compiled
    """The recurrence with a goal moving at ``rate`` over each step (arrays (n_steps, P), ``b`` (P,)).

    Same arithmetic as :func:`core.upg.rollout._discrete_ramped_numpy`: the
    lag behind a moving goal is the fixed point ``v* = rate / s``,
    ``e* = -4 v* / b``; where ``s < 1e-4`` the goal runs ahead alone.
    """
    n_steps, n_pop = goal_start.shape
    for p in range(n_pop):
        y = y0[p]
        v = 0.0
        ys[0, p] = y
        for n in range(n_steps):
            g = goal_start[n, p]
            r = rate[n, p]
            e = y - g
            if r != 0.0 and s[n, p] >= 1e-4:
                vs = r / s[n, p]
                es = -4.0 * vs / b[p]
                de = e - es
                dv = v - vs
                e_new = es + f11[n, p] * de + f12[n, p] * dv
                v = vs + f21[n, p] * de + f22[n, p] * dv
            else:
                e_new = f11[n, p] * e + f12[n, p] * v - r * steps[n]
                v = f21[n, p] * e + f22[n, p] * v
            y = g + r * steps[n] + e_new
            ys[n + 1, p] = y


discrete_ramped_fast = _compile(discrete_ramped)


def discrete_ramped_shared(goal_start, rate, steps, s, b, f11, f12, f21, f22, ys):  # pragma: no cover - compiled
    """:func:`discrete_ramped` from y0 = 0 for P goal paths sharing one stiffness: coefficients per step (n_steps,)."""
    n_steps, n_pop = goal_start.shape
    for p in range(n_pop):
        y = 0.0
        v = 0.0
        ys[0, p] = y
        for n in range(n_steps):
            g = goal_start[n, p]
            r = rate[n, p]
            e = y - g
            if r != 0.0 and s[n] >= 1e-4:
                vs = r / s[n]
                es = -4.0 * vs / b
                de = e - es
                dv = v - vs
                e_new = es + f11[n] * de + f12[n] * dv
                v = vs + f21[n] * de + f22[n] * dv
            else:
                e_new = f11[n] * e + f12[n] * v - r * steps[n]
                v = f21[n] * e + f22[n] * v
            y = g + r * steps[n] + e_new
            ys[n + 1, p] = y


discrete_ramped_shared_fast = _compile(discrete_ramped_shared)


def rhythm_sum(base, jumps, response, angular, phase, times, uniform, out):  # pragma: no cover - compiled
    """``out[p, n] = sum_m r[p, m, n] cos(angular[p, m] times[n] + phase[p, m])``.

    ``r = base[p, m] + sum_k jumps[p, m, k] response[q, k, n]`` with ``q = 0`` when
    ``response`` has one slice (gains shared) and ``q = p`` otherwise. With
    ``uniform`` (evenly spaced times) the cosine is advanced by an exact rotation
    per sample, re-anchored on ``cos`` every 128 samples (round-off stays ~1e-15).
    """
    n_pop, n_osc = base.shape
    n_jumps = jumps.shape[2]
    n_times = times.shape[0]
    shared = response.shape[0] == 1
    spacing = times[1] - times[0] if n_times > 1 else 0.0
    for p in range(n_pop):
        q = 0 if shared else p
        for n in range(n_times):
            out[p, n] = 0.0
        for m in range(n_osc):
            w = angular[p, m]
            rot_c, rot_s = math.cos(w * spacing), math.sin(w * spacing)
            cos_v, sin_v = 1.0, 0.0
            for n in range(n_times):
                if not uniform or n % 128 == 0:
                    arg = w * times[n] + phase[p, m]
                    cos_v, sin_v = math.cos(arg), math.sin(arg)
                r = base[p, m]
                for k in range(n_jumps):
                    r += jumps[p, m, k] * response[q, k, n]
                out[p, n] += r * cos_v
                cos_v, sin_v = cos_v * rot_c - sin_v * rot_s, sin_v * rot_c + cos_v * rot_s


rhythm_sum_fast = _compile(rhythm_sum)


def warm_up() -> float:
    """Compile (or load from cache) the kernels; returns the seconds it took."""
    import time

    t0 = time.perf_counter()
    f = np.ones((2, 1))
    discrete_recurrence_fast(np.zeros(1), np.zeros((2, 1)), f, f, f, f, np.empty((3, 1)))
    rhythm_sum_fast(np.ones((1, 1)), np.ones((1, 1, 1)), np.ones((1, 1, 2)), np.ones((1, 1)), np.zeros((1, 1)),
                    np.zeros(2), True, np.empty((1, 2)))
    return time.perf_counter() - t0

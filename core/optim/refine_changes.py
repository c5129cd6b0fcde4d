"""The last pass of the structure search: goal changes moved off the candidate grid, merged and dropped.

:func:`~core.optim.compact.find_structure` picks goal changes on a grid of
start times and ramp lengths; :func:`refine_changes` moves each one in time
and ramp, drops it, or merges a staircase of two into one reach, while the
same information criterion falls; :func:`merge_close_changes` then removes
changes closer than a motion file allows.
"""

from __future__ import annotations

import numpy as np

from core.optim.structure import goal_step_basis, harmonic_columns, loop_envelope
from core.upg.limits import MIN_KNOT_SPACING_S


def merge_close_changes(times: np.ndarray, ramps: np.ndarray,
                        min_gap: float = MIN_KNOT_SPACING_S) -> tuple[np.ndarray, np.ndarray]:
    """Drop goal changes that follow the previous one by less than ``min_gap`` s.

    Refining (:func:`refine_changes`) can move two changes onto (nearly) the same time; the earlier one
    would be in force for no time at all (and a motion file refuses knots that
    close). The later change is kept, except that the first goal stays at 0.

    Parameters
    ----------
    times, ramps : ndarray, shape (K,)
        Change times (sorted, ``times[0] == 0``) and their ramp lengths (s).

    Returns
    -------
    (times, ramps) : ndarray, shape (K',), K' <= K
    """
    times = np.asarray(times, dtype=np.float64)
    ramps = np.asarray(ramps, dtype=np.float64)
    keep = np.ones(times.size, dtype=bool)
    last = 0
    for k in range(1, times.size):
        if times[k] - times[last] < min_gap:
            if last == 0:
                keep[k] = False          # the first goal stays at t = 0
                continue
            keep[last] = False
        last = k
    times, ramps = times[keep], ramps[keep]
    # a ramp never runs past the next change (the model refuses that)
    if times.size > 1:
        ramps[:-1] = np.minimum(ramps[:-1], np.diff(times))
    return times, ramps


def refine_changes(t, search, times, ramps, b, omega, start, end, s, settings, harmonics: int = 1,
                   changes_inside: bool = False):
    """Move each chosen change's time and ramp off the candidate grid, then drop changes, while the criterion falls.

    The candidate grid is coarse in ramp length (a finer one would cost every
    search); a reach between two grid lengths otherwise buys a second change.
    The columns are the exact ones the search used: columns that left out the
    soft start (the first 2 s, with d = 10) scored sets differently from the
    search on short clips and dropped changes it had found (an MSR throw of
    1.7 s fitted by one constant goal).
    ``changes_inside``: the loop allows goal changes inside it (as the search did).
    Returns ``(times, ramps, criterion)`` sorted by time.
    """
    from core.optim.goals import _Design

    period = 2 * np.pi / omega
    fixed = [np.ones(t.size)]
    extra = 0
    if start is not None:
        env = loop_envelope(t, start, end, settings.a, settings.c)
        fixed.append(harmonic_columns(t, env, omega, harmonics))
        extra = 1 + (1 if end is None else 2)         # the clock and the edges; each joint's rhythm pays
        # for itself where it takes part (GoalSearch.criterion_with_participation)
    times, ramps = list(map(float, times)), list(map(float, ramps))

    cache: dict = {}

    def columns(pairs) -> None:
        """Step responses of the (time, ramp) pairs not computed yet, in one batch."""
        missing = sorted({(round(a, 9), round(r, 9)) for a, r in pairs} - set(cache))
        if missing:
            cols = goal_step_basis(t, np.array([m[0] for m in missing]), b, settings.d, settings.dt,
                                   np.array([m[1] for m in missing]))
            cache.update({m: cols[:, i] for i, m in enumerate(missing)})

    def design_of(ts, rs, rhythm: bool = True):
        columns(zip(ts, rs))
        cols = np.column_stack([cache[(round(a, 9), round(r, 9))] for a, r in zip(ts, rs)])
        loop = [np.atleast_2d(f.T).T for f in fixed[1:]] if rhythm else []
        return np.column_stack([1.0 - cols[:, 0]] + loop + [cols])

    def params_of(rs):
        return search.n_joints * len(rs) + extra + sum(1 + (r > 0) for r in rs[1:])

    def sse_with_one_more(ts, rs, cand, rhythm):
        """Per-joint SSE of the set and of it plus each candidate column: one QR, exact one-column updates."""
        d = _Design(search, design_of(ts, rs, rhythm), cand)
        sse = d.sse()
        more = []
        for c in range(cand.shape[1]):
            drop = [proj[c] ** 2 / norm[c] if norm[c] > 1e-12 else np.zeros(proj.shape[1])
                    for _, _, norm, proj, _ in d.items]
            more.append(np.maximum(sse - np.concatenate(drop), 0.0))
        return sse, more

    def crit_of(sse_with, sse_without, rs):
        if start is None:
            return search.criterion(sse_with, params_of(rs))
        return search.criterion_with_participation(sse_with, sse_without, 2 * harmonics, params_of(rs))

    def with_one_more(ts, rs, pairs):
        """Criteria of the set ``ts, rs`` and of it plus each of ``pairs``."""
        columns(pairs)
        cand = np.column_stack([cache[(round(a, 9), round(r, 9))] for a, r in pairs]) if pairs \
            else np.zeros((t.size, 1))
        sse, more = sse_with_one_more(ts, rs, cand, True)
        sse0, more0 = sse_with_one_more(ts, rs, cand, False) if start is not None else (sse, more)
        base = crit_of(sse, sse0, rs)
        out = [crit_of(m, m0, rs + [r]) for m, m0, (_, r) in zip(more, more0, pairs)]
        return base, out

    def valid(ts, rs):
        order = np.argsort(ts)
        ts_, rs_ = np.asarray(ts)[order], np.asarray(rs)[order]
        if ts_[0] != 0.0 or rs_[0] != 0.0 or np.any(np.diff(ts_) <= 0):
            return False
        if np.any(ts_[:-1] + rs_[:-1] > ts_[1:] + 1e-9) or ts_[-1] + rs_[-1] > t[-1]:
            return False
        if start is not None and not changes_inside:
            inside = (ts_ + rs_ > start + period) & (ts_ < (end if end is not None else np.inf)) & (rs_ < period)
            if inside.any():
                return False
        return True

    best, _ = with_one_more(times, ramps, [])
    step = s.goal_step_s
    for _ in range(2):
        moved = False
        k = 1
        while k < len(times):
            # member k moved in time and ramp, or dropped: all from one factorisation of the others
            rest_t, rest_r = times[:k] + times[k + 1:], ramps[:k] + ramps[k + 1:]
            pairs = []
            for dt_ in (-step, 0.0, step):
                for dr in (-0.1, 0.0, 0.1):
                    if dt_ == 0.0 and dr == 0.0:
                        continue
                    pair = (times[k] + dt_, max(0.0, ramps[k] + dr))
                    if valid(rest_t + [pair[0]], rest_r + [pair[1]]):
                        pairs.append(pair)
            dropped, moves = with_one_more(rest_t, rest_r, pairs)
            options = [(dropped, None)] + list(zip(moves, pairs))
            crit, pair = min(options, key=lambda o: o[0])
            if crit < best - 1e-9:
                best, moved = crit, True
                if pair is None:
                    times, ramps = rest_t, rest_r
                    continue
                times, ramps = rest_t[:k] + [pair[0]] + rest_t[k:], rest_r[:k] + [pair[1]] + rest_r[k:]
            k += 1
        # a staircase of two changes that is one reach: one change ramping over both
        k = 1
        while k < len(times) - 1:
            span = times[k + 1] + ramps[k + 1] - times[k]
            rest_t, rest_r = times[:k] + times[k + 2:], ramps[:k] + ramps[k + 2:]
            pairs = [(times[k] + shift, max(0.0, share * span - shift))
                     for share in (0.5, 0.75, 1.0) for shift in (0.0, 0.25 * span)]
            pairs = [p for p in pairs if valid(rest_t + [p[0]], rest_r + [p[1]])]
            if pairs:
                _, merged = with_one_more(rest_t, rest_r, pairs)
                c = int(np.argmin(merged))
                if merged[c] < best - 1e-9:
                    best, moved = merged[c], True
                    times, ramps = rest_t[:k] + [pairs[c][0]] + rest_t[k:], rest_r[:k] + [pairs[c][1]] + rest_r[k:]
                    continue
            k += 1
        if not moved:
            break
    order = np.argsort(times)
    return np.asarray(times)[order], np.asarray(ramps)[order], best

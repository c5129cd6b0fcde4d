"""Where the loop lies: its criterion at one placement, its edges searched, an open loop closed.

Used by :func:`core.optim.compact.find_structure`: each placement of the loop
is scored by the information criterion with the loop's rhythm columns in the
design and no goal change inside it (:func:`loop_criterion`);
:func:`search_loop` moves its edges in quarter periods; :func:`close_open_loop`
weighs closings of an open loop before the data's end.
"""

from __future__ import annotations

import numpy as np

from core.optim.candidates import observable
from core.optim.goals import floor_squared, select_goal_times
from core.optim.structure import harmonic_columns, loop_envelope

#: Harmonics of the clock the loop search holds (the final fit holds those the samples show).
SEARCH_HARMONICS = 1


def loop_criterion(t, search, basis, basis_b, grid, omega, start, end, s, settings, refine: bool = False,
                    harmonics: int = SEARCH_HARMONICS, changes_inside: bool = False):
    """Criterion and goals of one loop placement: (criterion, chosen candidate indices).

    The goals are searched with every scored joint's rhythm columns in the design; the
    criterion returned lets each joint take part in the loop only where that pays
    (:func:`participation_criterion`). ``changes_inside``: goal changes may lie inside the
    loop too (see :func:`rhythm_carries_posture`).
    """
    env = loop_envelope(t, start, end, settings.a, settings.c)
    rhythm = harmonic_columns(t, env, omega, harmonics)
    fixed = np.column_stack([1.0 - basis[:, 0], basis[:, 0], rhythm])
    period = 2 * np.pi / omega
    # no goal change inside the loop after its first period (a raise may end once the waving has begun)
    # inside the loop the goals hold, but for drifts slower than a period (posture, not rhythm)
    inside = (grid.ends > start + period) & (grid.starts < (end if end is not None else np.inf)) \
        & (grid.lengths < period) & (not changes_inside)
    allowed = observable(grid, t, search.seen, basis_b) & ~inside
    extra = search.n_joints * 2 * harmonics + 1 + (1 if end is None else 2)
    chosen, crit, _ = select_goal_times(search, fixed, basis, allowed, s.max_goals, extra,
                                        starts=grid.starts, ends=grid.ends, refine=refine)
    return participation_criterion(search, basis, rhythm, chosen, grid, 1 + (1 if end is None else 2)), chosen


def participation_criterion(search, basis, rhythm, chosen, grid, loop_params: int) -> float:
    """The criterion of a loop and goal set in which each joint takes part in the loop only if that pays.

    A joint that does not wave would pay for rhythm columns it does not use (a one-arm wave
    paid for both arms' oscillators); each joint counts the better of its fit with the rhythm
    columns (and their ``2 H`` numbers) and its fit without them, as the final fit prunes them.
    """
    from core.optim.goals import _Design

    goals = np.column_stack([1.0 - basis[:, 0], basis[:, chosen]])
    empty = np.zeros((basis.shape[0], 1))
    sse_without = _Design(search, goals, empty).sse()
    sse_with = _Design(search, np.column_stack([goals, rhythm]), empty).sse()
    ramp = (grid.ends > grid.starts).astype(int)
    params = search.n_joints * len(chosen) + sum(1 + ramp[c] for c in chosen if c != 0) + loop_params
    return search.criterion_with_participation(sse_with, sse_without, rhythm.shape[1], params)


def close_open_loop(t, search, basis, basis_b, grid, omega, start, s, settings, harmonics):
    """The best closing of an open loop up to two periods before the data's end: ``(crit, chosen, end)`` or None."""
    period = 2 * np.pi / omega
    t_end = float(t[-1])
    ends = [t_end - 0.25 * k * period for k in range(2, 9)]
    ends = [e for e in ends if start + s.min_cycles * period <= e]
    if not ends:
        return None
    scored = [(loop_criterion(t, search, basis, basis_b, grid, omega, start, e, s, settings,
                               harmonics=harmonics)[0], e) for e in ends]
    _, end = min(scored)
    crit, chosen = loop_criterion(t, search, basis, basis_b, grid, omega, start, end, s, settings, refine=True,
                                   harmonics=harmonics)
    return crit, chosen, end


def search_loop(t, search, basis, basis_b, grid, omega, loop, s, settings, harmonics: int = SEARCH_HARMONICS):
    """Coordinate search of the loop's edges in quarter periods around the envelope's: (crit, chosen, start, end).

    The start moves from half a period earlier to a period later, a closed end a period either way;
    an open end (the waving lasts to the end of the data) stays open.
    """
    period = 2 * np.pi / omega
    t_end = float(t[-1])
    start, end = loop
    cache: dict = {}

    def evaluate(a, e):
        key = (round(a, 6), None if e is None else round(e, 6))
        if key not in cache:
            cache[key] = loop_criterion(t, search, basis, basis_b, grid, omega, a, e, s, settings,
                                         harmonics=harmonics)
        return cache[key]

    def ends(a):
        # an open loop stays open: the envelope says the waving lasts to the end of the data
        if end is None:
            return {None}
        cands = set()
        for k in range(-4, 5, 2):
            e = end + 0.25 * k * period
            if e >= t_end - 0.5 * period:
                cands.add(None)
            elif a + s.min_cycles * period <= e:
                cands.add(e)
        return cands or {end}

    def starts(e):
        cands = set()
        for k in (-1, 0, 1, 2):
            a = max(0.0, start + 0.25 * k * period)
            a = 0.0 if a < 0.5 * period else a
            if (e if e is not None else t_end) - a >= s.min_cycles * period:
                cands.add(a)
        return cands or {start}

    best_start, best_end = start, end
    best_end = min(ends(best_start), key=lambda e: evaluate(best_start, e)[0])
    best_start = min(starts(best_end), key=lambda a: evaluate(a, best_end)[0])
    crit, chosen = evaluate(best_start, best_end)
    return crit, chosen, best_start, best_end


#: A joint's oscillators carry a posture change, not a rhythm, when they explain less than
#: nothing of the joint's own waving inside the loop (its rhythm share below this) ...
POSTURE_SHARE = 0.0
#: ... while swinging it by at least this many resolution floors RMS (:func:`~core.optim.goals.floor_squared`).
POSTURE_VISIBLE = 1.0


def carries_posture(y: np.ndarray, valid: np.ndarray, times: np.ndarray, osc: np.ndarray, inside: np.ndarray,
                    scale: float, period: float) -> bool:
    """The oscillators' part ``osc`` of one joint is a posture change, not its waving.

    The joint's waving is what it does about its posture, the running median of its
    samples over one period of the clock (a median keeps a raise or a lowering and
    removes an oscillation; the benchmark's band-pass is not used, as it would call a
    slow rhythm near its edge posture). The oscillators carry a posture change when they
    explain less than nothing of that waving inside the loop
    (``var(wave - osc) > var(wave)``, :data:`POSTURE_SHARE`) while they swing the joint
    visibly (:data:`POSTURE_VISIBLE`).

    Parameters
    ----------
    y, osc : ndarray, shape (n,)
        The joint's samples and its oscillators' part, both divided by ``scale``.
    valid, inside : ndarray of bool, shape (n,)
        The valid samples; the loop's samples.
    times : ndarray, shape (n,)
    scale : float
        The joint's range (deg).
    period : float
        The clock's period (s).
    """
    from scipy.ndimage import median_filter

    use = valid & inside
    if use.sum() < 8:
        return False
    filled = np.interp(times, times[valid], y[valid])
    width = max(3, int(round(period / float(np.median(np.diff(times))))) | 1)     # one period, odd
    wave = filled - median_filter(filled, size=width, mode="nearest")
    var_wave = float(np.var(wave[use]))
    var_miss = float(np.var(wave[use] - osc[use]))
    swing = float(np.sqrt(np.mean(osc[use] ** 2)))
    return var_miss > (1.0 - POSTURE_SHARE) * var_wave and swing >= POSTURE_VISIBLE * np.sqrt(floor_squared(scale))


def rhythm_carries_posture(t, joints, basis, chosen, omega, start, end, settings,
                           harmonics: int = SEARCH_HARMONICS) -> list[int]:
    """Scored joints whose fitted rhythm inside the loop is a posture change, not waving: their indices.

    Goals hold inside a loop, so a lowering (or a raise) the loop covers can only be fitted by
    the oscillators, and it can be cheaper in the criterion than the goal change that is really
    there (MSR a01_s03_e01: a shoulder held at 150 degrees, lowered in the clip's last 0.7 s
    inside an open loop, got 22 degrees of 1.3 Hz swing). Such a joint's oscillators explain
    less than nothing of its own waving while they swing it visibly (:func:`carries_posture`).
    """
    scored = [j for j in joints if j.scored] or joints
    env = loop_envelope(t, start, end, settings.a, settings.c)
    rhythm = harmonic_columns(t, env, omega, harmonics)
    inside = env > 0.5
    design = np.column_stack([1.0 - basis[:, 0], basis[:, 0], basis[:, chosen], rhythm])
    out = []
    for k, j in enumerate(scored):
        v = j.valid
        y = j.values / j.scale
        coef, *_ = np.linalg.lstsq(design[v], y[v], rcond=None)
        if carries_posture(y, v, t, rhythm @ coef[-rhythm.shape[1]:], inside, j.scale, 2 * np.pi / omega):
            out.append(k)
    return out
